"""Publishes the IoT nodes' packets over MQTT (QoS 1) and counts what reached the broker.

A packet counts as *published* once the broker acknowledged it (PUBACK). While the broker is
down or unset, packets are counted as *unpublished* and dropped: they never existed for the
companion, and the mock keeps flying. The connection is retried every `RETRY_S` wall seconds.

The broker's URL carries its security (`mqtt_link.BrokerAddress`: credentials, TLS); with a fleet
key every packet carries its node's authenticator (`mqtt_link.FleetKey`), as a real node would.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

import aiomqtt

from mqtt_link import BrokerAddress, FleetKey
from sitl_mock.iot import Packet

log = logging.getLogger(__name__)

RETRY_S = 1.0
PUBLISH_TIMEOUT_S = 5.0
BATCH = 200
# Packets waiting for the broker beyond this are dropped as unpublished (a world far faster than
# the broker must not grow the mock's memory without bound).
MAX_PENDING = 20_000

__all__ = ["BrokerAddress", "IoTPublisher"]


class IoTPublisher:
    def __init__(self, broker: BrokerAddress | None, client_id: str = "sitl-mock-iot",
                 key: FleetKey | None = None) -> None:
        self.broker = broker
        self.client_id = client_id
        self.key = key
        self.published = 0
        self.unpublished = 0
        self.connected = False
        self._queue: asyncio.Queue[Packet] = asyncio.Queue()
        self._outage_reported = False
        self._overload_reported = False
        self._in_flight = 0

    def offer(self, packets: list[Packet]) -> None:
        """Hand over a slot's packets; never blocks the flight."""
        if not self.connected:
            self.unpublished += len(packets)
            return
        room = max(MAX_PENDING - self._queue.qsize(), 0)
        for p in packets[:room]:
            self._queue.put_nowait(p)
        if len(packets) > room:
            self.unpublished += len(packets) - room
            if not self._overload_reported:
                log.warning("MQTT: more than %d packets waiting for the broker; dropping (unpublished)",
                            MAX_PENDING)
                self._overload_reported = True

    async def run(self) -> None:
        if self.broker is None:
            return
        while True:
            try:
                client = aiomqtt.Client(self.broker.host, self.broker.port, identifier=self.client_id,
                                        timeout=PUBLISH_TIMEOUT_S, **self.broker.client_options())
                # A batch is BATCH publishes in flight at once, by design: no warning for it.
                client.pending_calls_threshold = BATCH + 10
                async with client:
                    self.connected = True
                    self._outage_reported = False
                    log.info("MQTT: connected to %s", self.broker.url)
                    await self._publish_forever(client)
            except aiomqtt.MqttError as exc:
                self._drop_queue()
                if not self._outage_reported:
                    log.warning("MQTT broker %s unreachable (%s); IoT packets are counted as unpublished "
                                "until it answers", self.broker.url, exc)
                    self._outage_reported = True
            finally:
                self.connected = False
            await asyncio.sleep(RETRY_S)

    async def _publish_forever(self, client: aiomqtt.Client) -> None:
        while True:
            batch = [await self._queue.get()]
            while not self._queue.empty() and len(batch) < BATCH:
                batch.append(self._queue.get_nowait())
            self._in_flight = len(batch)
            results = await asyncio.gather(
                *(client.publish(p.topic, p.payload(self.key), qos=1, timeout=PUBLISH_TIMEOUT_S)
                  for p in batch),
                return_exceptions=True)
            self._in_flight = 0
            failed = [r for r in results if isinstance(r, BaseException)]
            self.published += len(batch) - len(failed)
            self.unpublished += len(failed)
            if failed:
                raise aiomqtt.MqttError(f"{len(failed)} of {len(batch)} publishes failed: {failed[0]}")

    def _drop_queue(self) -> None:
        with contextlib.suppress(asyncio.QueueEmpty):
            while True:
                self._queue.get_nowait()
                self.unpublished += 1

    def pending(self) -> int:
        """Packets handed over whose fate is not known yet (queued, or awaiting PUBACK)."""
        return self._queue.qsize() + self._in_flight

    async def settle(self, within_s: float) -> None:
        """Wait (at most `within_s` wall seconds) until every packet handed over is acknowledged."""
        deadline = asyncio.get_running_loop().time() + within_s
        # A short poll over several counters, once, at exit.
        while self.connected and self.pending() and asyncio.get_running_loop().time() < deadline:  # noqa: ASYNC110
            await asyncio.sleep(0.02)
