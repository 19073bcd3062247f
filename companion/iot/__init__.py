"""The companion's MQTT clients: the broker's address and the one reconnect loop they share, the IoT
collector and its durable packet store, the forwarder to the ground, the topic names.

`companion.iot.embedded_broker` (amqtt, for the demo) is imported on its own."""

from companion.iot.broker import (
    Backoff,
    BrokerAddress,
    BrokerUrlError,
    RunningTask,
    make_client,
    reconnecting,
)
from companion.iot.collector import IotCollector
from companion.iot.forwarder import Forwarder
from companion.iot.packet_store import IotPacket, PacketStore, PacketStoreError, StoredPacket, parse_packet
from companion.iot.topics import IOT_TOPIC, check_uav_id, uav_topic

__all__ = [
    "IOT_TOPIC", "Backoff", "BrokerAddress", "BrokerUrlError", "Forwarder", "IotCollector", "IotPacket",
    "PacketStore", "PacketStoreError", "RunningTask", "StoredPacket", "check_uav_id", "make_client",
    "parse_packet", "reconnecting", "uav_topic",
]
