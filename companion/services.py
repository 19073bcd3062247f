"""The MQTT services around a flight, started before it and stopped after: the reporter, the packet
store, the collector and (with a ground broker) the forwarder.

Kept apart from the flight so that whoever runs it (the `fly` command, the demo) decides when the
collection ends: the demo stops the mock autopilot first, so that every packet it published is in.
"""

from __future__ import annotations

import logging
from pathlib import Path
from types import TracebackType

from companion.iot.collector import IotCollector
from companion.iot.forwarder import Forwarder
from companion.iot.packet_check import PacketRules
from companion.iot.packet_store import PacketStore
from companion.report.reporter import Reporter

log = logging.getLogger(__name__)


class MqttServices:
    def __init__(self, mqtt: str | None, *, uav_id: str, store: Path, ground_mqtt: str | None = None,
                 rules: PacketRules | None = None) -> None:
        self.mqtt = mqtt
        # The reports (status, slots, events) are for the ground: they go where the packets are
        # forwarded, when a ground broker is named, and to the nodes' broker otherwise.
        self.reporter = Reporter(ground_mqtt or mqtt, uav_id=uav_id)
        self.store = PacketStore(store) if mqtt is not None else None
        self.collector = (IotCollector(self.store, mqtt, client_id=f"fastorslow-{uav_id}-iot", rules=rules)
                          if self.store is not None and mqtt is not None else None)
        # Packets go on to a ground broker when one is named; they stay in the store either way.
        self.forwarder = (Forwarder(self.store, ground_mqtt, uav_id=uav_id)
                          if self.store is not None and ground_mqtt is not None else None)

    async def __aenter__(self) -> MqttServices:
        self.reporter.online()
        if self.collector is not None:
            self.collector.start()
            if not await self.collector.wait_subscribed(5.0):
                log.warning("IoT collector not subscribed yet (broker %s); the flight goes on",
                            self.collector.broker.url)
        if self.forwarder is not None:
            self.forwarder.start()
        return self

    async def __aexit__(self, kind: type[BaseException] | None, error: BaseException | None,
                        trace: TracebackType | None) -> None:
        if self.collector is not None:
            await self.collector.stop()
        if self.forwarder is not None:
            await self.forwarder.stop()
        if self.store is not None:
            kept = self.store.count()
            self.store.close()
            log.info("packet store %s flushed and closed: %d packets kept", self.store.path, kept)
        await self.reporter.offline()
