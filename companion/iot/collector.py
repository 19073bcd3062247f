"""Collects the IoT nodes' packets off MQTT into the packet store, and counts them per slot (the paper's d).

A packet is acknowledged to the broker only after the store has committed it: aiomqtt 2.5 has no
manual-ack option of its own, but its paho-mqtt client underneath does (`manual_ack_set`, `ack`), and
the collector uses it. The session is persistent (a fixed client id, clean_session=False, QoS 1
subscription), so what the broker delivered but did not get an ack for, and what arrived while the
collector was away, is sent again when it reconnects. Hence: a packet that reached the broker is
either in the store or still held by the broker, whatever fails on the companion's side; a second
copy is ignored by the store (unique node and seq).

If the store cannot commit (disk full, I/O error), the collector acknowledges nothing of that batch,
drops the connection and reconnects after a backoff; the broker then resends the batch.
"""

from __future__ import annotations

import asyncio
import logging
import sqlite3
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import replace

import aiomqtt

from companion.iot.broker import Backoff, BrokerAddress, RunningTask, make_client, reconnecting
from companion.iot.packet_check import PacketRules
from companion.iot.packet_store import PacketStore, Received, StoreOutcome
from companion.iot.topics import IOT_TOPIC

LOG = logging.getLogger(__name__)
WARN_EVERY_S = 5.0


class IotCollector:
    """Subscribes to the IoT packets, keeps each one in `store` before acking it, counts d per slot.

    Start it with `start()` (or `await run()` in a task of your own) inside the running event loop;
    the counters are plain reads and never wait for the broker or the disk.
    """

    def __init__(
        self,
        store: PacketStore,
        broker: BrokerAddress | str,
        *,
        client_id: str = "fastorslow-companion-iot",
        topic: str = IOT_TOPIC,
        batch_limit: int = 500,
        backoff: Backoff | None = None,
        rules: PacketRules | None = None,
    ) -> None:
        self.store = store
        self.rules = rules or PacketRules()
        """What a packet must satisfy to be stored (this world's nodes, the clock, the fleet key)."""
        self.broker = broker if isinstance(broker, BrokerAddress) else BrokerAddress.parse(broker)
        self.client_id = client_id
        self.topic = topic
        self.batch_limit = batch_limit
        self.backoff = backoff or Backoff()
        self._per_slot: Counter[int] = Counter()
        self._per_cell: Counter[int] = Counter()
        self._per_slot_cell: Counter[tuple[int, int]] = Counter()
        self._counted: set[tuple[str, int]] = set()
        self._stored = 0
        self._duplicates = 0
        self._quarantined: Counter[str] = Counter()
        self._unstored = 0
        self._last_warned = -float("inf")
        self._connections = 0
        self._subscribed = asyncio.Event()
        self._running = RunningTask(self.run, "iot-collector")

    # --- what the slot loop reads ------------------------------------------------------------------

    def packets_in_slot(self, slot: int) -> int:
        """Nodes whose packet for `slot` (its `slot` field, the autopilot's slot number) is stored: d of
        that slot. A node sends at most one packet a slot, so a second (node, slot) is stored but not
        counted: whoever can publish as a node cannot lift d past the number of nodes."""
        return self._per_slot[slot]

    def packets_in_slot_cell(self, slot: int, cell: int) -> int:
        """New packets stored so far of slot `slot` (the mock's slot number) from cell `cell`'s nodes."""
        return self._per_slot_cell[slot, cell]

    def follow_clock(self, current_slot: Callable[[], int | None]) -> None:
        """Judge each packet's slot against the autopilot's slot now (the flight's clock, once known)."""
        self.rules = replace(self.rules, current_slot=current_slot)

    def packets_in_cell(self, cell: int) -> int:
        return self._per_cell[cell]

    def stored_count(self) -> int:
        """Packets this collector stored (first copies only) since it was made."""
        return self._stored

    def duplicate_count(self) -> int:
        return self._duplicates

    def quarantined_count(self) -> int:
        """Payloads refused and quarantined (of every kind, `unstored` included)."""
        return sum(self._quarantined.values())

    def quarantine_counts(self) -> dict[str, int]:
        """Refused payloads by kind (companion.iot.packet_check's kinds, and 'store')."""
        return dict(self._quarantined)

    def unstored_count(self) -> int:
        """Packets of this world the store refused (quarantined as kind 'store'): lost to the flight."""
        return self._unstored

    @property
    def connections(self) -> int:
        """How many times a connection was established (1 + the number of reconnections)."""
        return self._connections

    @property
    def subscribed(self) -> bool:
        return self._subscribed.is_set()

    async def wait_subscribed(self, within_s: float) -> bool:
        """Wait until the subscription stands (the broker then queues packets for us); False on timeout."""
        try:
            await asyncio.wait_for(self._subscribed.wait(), within_s)
        except TimeoutError:
            return False
        return True

    # --- running -----------------------------------------------------------------------------------

    def start(self) -> asyncio.Task[None]:
        """Run the collector in a task of its own (kept here, so it is not garbage-collected)."""
        return self._running.start()

    async def stop(self) -> None:
        await self._running.stop()

    async def run(self) -> None:
        """Collect until cancelled, reconnecting with backoff whenever the broker or the store fails."""
        await reconnecting("IoT collector", self.broker, self.backoff, self._new_client, self._session,
                           log=LOG, on_drop=self._subscribed.clear)

    def _new_client(self) -> aiomqtt.Client:
        client = make_client(self.broker, identifier=self.client_id, persistent_session=True)
        # aiomqtt 2.5 exposes no manual ack; paho-mqtt underneath acks QoS 1 when its on_message
        # returns, i.e. before we stored anything, unless told otherwise.
        client._client.manual_ack_set(True)
        return client

    async def _session(self, client: aiomqtt.Client) -> bool:
        # Consume before the SUBACK: a broker holding queued packets for our session may send
        # them first and wait for their acks before it answers the SUBSCRIBE (amqtt does).
        consuming = asyncio.create_task(self._consume(client))
        try:
            await client.subscribe(self.topic, qos=1)
            self._connections += 1
            self._subscribed.set()
            self.backoff.reset()
            LOG.info("IoT collector: subscribed to %s at %s", self.topic, self.broker.url)
            await consuming
        except sqlite3.Error as error:
            LOG.error("IoT collector: the store could not commit (%s); nothing of the batch was acked, "
                      "the broker resends it after the reconnection", error)
        finally:
            consuming.cancel()
            await asyncio.gather(consuming, return_exceptions=True)
        return False

    async def _consume(self, client: aiomqtt.Client) -> None:
        paho = client._client
        messages = client.messages
        async for first in messages:
            batch = [first]
            # Whatever has queued up meanwhile goes into the same transaction: one fsync per burst.
            while len(messages) > 0 and len(batch) < self.batch_limit:
                batch.append(await anext(messages))
            await self._keep(batch)
            for message in batch:
                if message.qos > 0:
                    # If the link is gone the ack fails; the broker resends and the store ignores it.
                    paho.ack(message.mid, message.qos)

    async def _keep(self, batch: list[aiomqtt.Message]) -> None:
        now = time.time()
        received = [Received(message.topic.value, _payload_bytes(message.payload), now) for message in batch]
        outcome = await asyncio.to_thread(self._store_and_count, received)
        if outcome.quarantined and time.monotonic() - self._last_warned > WARN_EVERY_S:
            # At most one line every few seconds, however fast the junk comes: the counts say the rest.
            self._last_warned = time.monotonic()
            kinds = ", ".join(f"{count} {kind}" for kind, count in sorted(self._quarantined.items()))
            LOG.warning("IoT collector: %d payload(s) refused and quarantined so far (%s)",
                        self.quarantined_count(), kinds)

    def _store_and_count(self, received: list[Received]) -> StoreOutcome:
        # Counted in the worker thread right after the commit: a stop() that cancels the awaiting
        # task between the two cannot leave a stored packet uncounted.
        outcome = self.store.store(received, self.rules)
        for packet in outcome.new:
            if (packet.node, packet.slot) not in self._counted:
                self._counted.add((packet.node, packet.slot))
                self._per_slot[packet.slot] += 1
                self._per_cell[packet.cell] += 1
                self._per_slot_cell[packet.slot, packet.cell] += 1
        self._stored += len(outcome.new)
        self._duplicates += outcome.duplicates
        self._quarantined.update(outcome.kinds)
        self._unstored += outcome.unstored
        return outcome


def _payload_bytes(payload: object) -> bytes:
    if isinstance(payload, bytes | bytearray):
        return bytes(payload)
    if payload is None:
        return b""
    return str(payload).encode()
