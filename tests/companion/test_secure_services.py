"""The companion's three MQTT clients on a locked-down mosquitto (no anonymous clients, passwords, the
project's ACL, TLS): the collector stores the mock's signed packets and refuses a spoofed node that
holds a broker account but no node key; the reporter and the forwarder reach the ground over TLS."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import aiomqtt
from mqtt_broker import MosquittoBroker
from waiting import wait_for

from companion.iot.broker import Backoff
from companion.iot.packet_check import PacketRules
from companion.services import MqttServices
from mqtt_link import BrokerAddress, FleetKey
from policies.world.scenario import load
from sitl_mock.draws import CommonDraws
from sitl_mock.iot import SCHEMA, IoTNodes
from sitl_mock.iot_publisher import IoTPublisher

TINY = load("tiny")


def client(url: str, identifier: str) -> aiomqtt.Client:
    address = BrokerAddress.parse(url)
    return aiomqtt.Client(address.host, address.port, identifier=identifier, timeout=5,
                          protocol=aiomqtt.ProtocolVersion.V311, **address.client_options())


async def test_a_spoofed_node_is_refused_and_every_real_packet_stored(secure_mosquitto: MosquittoBroker,
                                                                     tmp_path: Path) -> None:
    broker = secure_mosquitto
    key = FleetKey.generate(tmp_path / "fleet.key")
    ground_seen: list[tuple[str, bytes]] = []
    async with client(broker.secure_url("ground"), "ground-watch") as ground:
        await ground.subscribe("fastorslow/uav/#", qos=1)

        async def watch() -> None:
            async for message in ground.messages:
                ground_seen.append((message.topic.value, bytes(message.payload)))  # type: ignore[arg-type]

        watching = asyncio.create_task(watch())
        services = MqttServices(broker.secure_url("uav1"), uav_id="uav1", store=tmp_path / "packets.sqlite",
                                ground_mqtt=broker.secure_url("uav1"), rules=PacketRules.of(TINY, key))
        async with services as iot:
            assert iot.collector is not None and iot.collector.subscribed
            # A spoofer with the nodes' broker account, but no node key, publishes first.
            draws = IoTNodes(TINY, CommonDraws(3))
            packets = [p for slot in range(30) for p in draws.send(1, slot, float(slot))]
            async with client(broker.secure_url("nodes"), "spoofer") as spoofer:
                for p in packets:
                    fake = {"schema": SCHEMA, "node": p.node, "cell": p.cell, "node_index": p.node_index,
                            "seq": p.seq, "ts": p.ts, "slot": p.slot, "mac": "0" * 64}
                    await spoofer.publish(p.topic, json.dumps(fake), qos=1)
            nodes = IoTPublisher(BrokerAddress.parse(broker.secure_url("nodes")), key=key)
            publishing = asyncio.create_task(nodes.run())
            try:
                assert await wait_for(lambda: nodes.connected, 10)
                nodes.offer(packets)
                assert await wait_for(lambda: iot.collector is not None
                                      and iot.collector.stored_count() == len(packets), 15)
                assert iot.forwarder is not None
                assert await wait_for(lambda: iot.forwarder is not None
                                      and iot.forwarder.forwarded == len(packets), 15)
            finally:
                publishing.cancel()
                await asyncio.gather(publishing, return_exceptions=True)
            assert nodes.published == len(packets)
            assert iot.collector.quarantine_counts() == {"authenticator": len(packets)}
            assert iot.collector.duplicate_count() == 0
            stored = {p.packet.payload for p in iot.store.packets()} if iot.store else set()
            assert stored == {p.payload(key).encode() for p in packets}
        assert await wait_for(lambda: sum(t.endswith("/data") for t, _ in ground_seen) == len(packets), 10)
        statuses = [json.loads(p)["state"] for t, p in ground_seen if t == "fastorslow/uav/uav1/status"]
        assert statuses[0] == "online" and statuses[-1] == "offline"
        watching.cancel()
        await asyncio.gather(watching, return_exceptions=True)


async def test_an_anonymous_companion_is_kept_out_and_the_flight_goes_on(secure_mosquitto: MosquittoBroker,
                                                                        tmp_path: Path) -> None:
    url = f"mqtt://127.0.0.1:{secure_mosquitto.port}"  # neither TLS nor an account
    services = MqttServices(url, uav_id="uav1", store=tmp_path / "packets.sqlite")
    assert services.collector is not None
    services.collector.backoff = Backoff(first=0.05, longest=0.2)
    started = asyncio.get_running_loop().time()
    async with services as iot:
        assert iot.collector is not None and not iot.collector.subscribed
        assert not iot.reporter.connected
    # Entering waits at most its few seconds for the subscription, and leaving never hangs.
    assert asyncio.get_running_loop().time() - started < 15
