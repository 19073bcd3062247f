"""Forwards the stored IoT packets to a ground broker whenever one is reachable.

Each packet goes to `fastorslow/uav/<uav_id>/data` with QoS 1, wrapped as
`{"schema": "fast-or-slow/uav-data/1", "uav_id", "ts" (when forwarded), "received_at" (when the
companion got it), "packet": <the node's packet, as it sent it>}`, and is marked forwarded in the
store only once the ground broker's PUBACK came back. A link that drops mid-batch leaves the
unacknowledged packets waiting; they go again on the next connection, so the ground sees every
packet at least once and may see one twice (it deduplicates by the packet's node and seq, as the
companion's store does).
"""

from __future__ import annotations

import asyncio
import json
import logging
import time

import aiomqtt

from companion.iot.broker import Backoff, BrokerAddress, RunningTask, make_client, reconnecting
from companion.iot.packet_store import PacketStore, StoredPacket
from companion.iot.topics import uav_topic

DATA_SCHEMA = "fast-or-slow/uav-data/1"
LOG = logging.getLogger(__name__)


def data_payload(uav_id: str, stored: StoredPacket, now: float) -> bytes:
    packet = json.loads(stored.packet.payload)  # valid JSON: the store holds only well-formed packets
    return json.dumps({"schema": DATA_SCHEMA, "uav_id": uav_id, "ts": now,
                       "received_at": stored.received_at, "packet": packet}).encode()


class Forwarder:
    """Empties the store's waiting packets into the ground broker, batch by batch, acked one by one."""

    def __init__(
        self,
        store: PacketStore,
        ground: BrokerAddress | str,
        *,
        uav_id: str,
        client_id: str | None = None,
        batch: int = 50,
        idle_s: float = 0.5,
        backoff: Backoff | None = None,
    ) -> None:
        self.store = store
        self.ground = ground if isinstance(ground, BrokerAddress) else BrokerAddress.parse(ground)
        self.uav_id = uav_id
        self.topic = uav_topic(uav_id, "data")
        self.client_id = client_id or f"fastorslow-{uav_id}-forwarder"
        self.batch = batch
        self.idle_s = idle_s
        self.backoff = backoff or Backoff()
        self.forwarded = 0
        self.connections = 0
        self._connected = False
        self._running = RunningTask(self.run, "forwarder")

    @property
    def connected(self) -> bool:
        return self._connected

    def start(self) -> asyncio.Task[None]:
        return self._running.start()

    async def stop(self) -> None:
        await self._running.stop()

    async def run(self) -> None:
        """Forward until cancelled, reconnecting with backoff while the ground broker is away."""
        await reconnecting("forwarder", self.ground, self.backoff, self._new_client, self._session,
                           log=LOG, on_drop=self._dropped)

    def _new_client(self) -> aiomqtt.Client:
        client = make_client(self.ground, identifier=self.client_id, persistent_session=False)
        # A batch is `batch` publishes in flight at once, by design: no warning for it.
        client.pending_calls_threshold = self.batch + 10
        return client

    async def _session(self, client: aiomqtt.Client) -> bool:
        self._connected = True
        self.connections += 1
        self.backoff.reset()
        await self._forward(client)
        return False

    def _dropped(self) -> None:
        self._connected = False

    async def _forward(self, client: aiomqtt.Client) -> None:
        while True:
            waiting = await asyncio.to_thread(self.store.waiting, self.batch)
            if not waiting:
                await asyncio.sleep(self.idle_s)
                continue
            now = time.time()
            # aiomqtt's publish returns for QoS 1 only once the PUBACK has come back.
            results = await asyncio.gather(
                *(client.publish(self.topic, data_payload(self.uav_id, stored, now), qos=1)
                  for stored in waiting),
                return_exceptions=True,
            )
            acked = [stored.id for stored, result in zip(waiting, results, strict=True) if result is None]
            if acked:
                await self._mark_forwarded(acked)
            for result in results:
                if isinstance(result, BaseException):
                    raise result

    async def _mark_forwarded(self, ids: list[int]) -> None:
        # The worker thread commits whatever happens to the task awaiting it: a stop() meanwhile
        # waits for the commit and counts it, so that `forwarded` is what the store says.
        marking = asyncio.ensure_future(asyncio.to_thread(self.store.mark_forwarded, ids))
        try:
            self.forwarded += await asyncio.shield(marking)
        except asyncio.CancelledError:
            try:
                self.forwarded += await marking
            except Exception:
                LOG.exception("forwarder: marking %d forwarded packet(s) failed while stopping", len(ids))
            raise
