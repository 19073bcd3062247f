"""The locked-down link against a real mosquitto: no anonymous clients, passwords, the project's ACL, TLS.

The broker of each test is made by the `secure_mosquitto` fixture (tests/mqtt_security.py): a fresh CA,
broker and client certificates, a password file from mosquitto_passwd, and config/mosquitto/acl.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import aiomqtt
import pytest
from mqtt_broker import MosquittoBroker
from mqtt_security import BrokerSecurity
from waiting import wait_for

from mqtt_link import BrokerAddress, FleetKey, packet_fields_text
from policies.world.scenario import load
from sitl_mock.draws import CommonDraws
from sitl_mock.iot import SCHEMA, IoTNodes, Packet
from sitl_mock.iot_publisher import IoTPublisher


def client(url: str, identifier: str) -> aiomqtt.Client:
    address = BrokerAddress.parse(url)
    return aiomqtt.Client(address.host, address.port, identifier=identifier, timeout=5,
                          protocol=aiomqtt.ProtocolVersion.V311, **address.client_options())


async def refused(url: str) -> str:
    """The error a client connecting with `url` gets (the test fails if it is let in)."""
    try:
        async with client(url, "refused-client"):
            pass
    except aiomqtt.MqttError as error:
        return str(error)
    raise AssertionError(f"the broker let {BrokerAddress.parse(url).url} in")


async def test_anonymous_and_wrong_passwords_are_refused(secure_mosquitto: MosquittoBroker,
                                                         broker_security: BrokerSecurity) -> None:
    broker = secure_mosquitto
    assert "authoriz" in (await refused(broker.secure_url(None))).lower()
    assert "authoriz" in (await refused(broker.secure_url("uav1", password="guess"))).lower()
    assert "authoriz" in (await refused(broker.secure_url("mallory", password="x"))).lower()
    # Plain MQTT to the TLS listener, and TLS with another CA, never get through either.
    await refused(f"mqtt://uav1:uav1-secret@127.0.0.1:{broker.port}")
    other = BrokerSecurity.make(broker_security.directory.parent / "other-ca")
    await refused(f"mqtts://uav1:uav1-secret@127.0.0.1:{broker.port}?ca={other.ca}")
    # ... and the right account over TLS does.
    async with client(broker.secure_url("uav1"), "uav1-ok") as ok:
        await ok.publish("fastorslow/uav/uav1/status", b"{}", qos=1)


async def test_client_certificates_when_the_broker_asks_for_them(
        mosquitto_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    security = BrokerSecurity.make(tmp_path / "certs", require_certificate=True)
    broker = mosquitto_factory(security=security)
    await refused(broker.secure_url("uav1"))
    async with client(broker.secure_url("uav1", client_cert=True), "uav1-cert"):
        pass


async def test_the_acl_keeps_everyone_to_their_own_topics(secure_mosquitto: MosquittoBroker) -> None:
    """What the broker does not deliver is dropped silently (MQTT 3.1.1 has no refusal of a PUBLISH):
    each forbidden publish is followed by an allowed marker on the same topic; the marker arriving
    alone shows the forbidden one was dropped."""
    broker = secure_mosquitto
    seen: list[tuple[str, bytes]] = []
    async with client(broker.secure_url("ground"), "ground-watch") as ground, \
            client(broker.secure_url("uav1"), "uav1-watch") as uav1:
        await ground.subscribe("fastorslow/uav/#", qos=1)
        await uav1.subscribe("fastorslow/iot/#", qos=1)

        async def watch(watcher: aiomqtt.Client) -> None:
            async for message in watcher.messages:
                seen.append((message.topic.value, bytes(message.payload)))  # type: ignore[arg-type]

        watchers = [asyncio.create_task(watch(c)) for c in (ground, uav1)]
        try:
            async with client(broker.secure_url("nodes"), "nodes-1") as nodes, \
                    client(broker.secure_url("uav2"), "uav2-1") as uav2:
                forbidden = [(nodes, "fastorslow/uav/uav1/status", b"fake: pilot took over"),
                             (uav2, "fastorslow/uav/uav1/event", b"fake: from another uav"),
                             (ground, "fastorslow/iot/0/1", b"fake: ground as a node")]
                for publisher, topic, payload in forbidden:
                    await publisher.publish(topic, payload, qos=1)
                await uav1.publish("fastorslow/uav/uav1/status", b"marker-status", qos=1)
                await uav1.publish("fastorslow/uav/uav1/event", b"marker-event", qos=1)
                await nodes.publish("fastorslow/iot/0/1", b"marker-iot", qos=1)
                markers = {b"marker-status", b"marker-event", b"marker-iot"}
                assert await wait_for(lambda: markers <= {p for _, p in seen}, 10.0), seen
        finally:
            for task in watchers:
                task.cancel()
            await asyncio.gather(*watchers, return_exceptions=True)
    assert not [p for _, p in seen if p.startswith(b"fake")], seen


async def test_the_mocks_nodes_publish_signed_packets_through_the_locked_broker(
        secure_mosquitto: MosquittoBroker, tmp_path: Path) -> None:
    broker = secure_mosquitto
    key = FleetKey.generate(tmp_path / "fleet.key")
    received: list[dict[str, object]] = []
    async with client(broker.secure_url("uav1"), "uav1-collect") as uav1:
        await uav1.subscribe("fastorslow/iot/#", qos=1)
        publisher = IoTPublisher(BrokerAddress.parse(broker.secure_url("nodes")), key=key)
        running = asyncio.create_task(publisher.run())

        async def collect() -> None:
            async for message in uav1.messages:
                received.append(json.loads(message.payload))  # type: ignore[arg-type]

        collecting = asyncio.create_task(collect())
        try:
            assert await wait_for(lambda: publisher.connected, 10.0)
            nodes = IoTNodes(load("paper"), CommonDraws(1))
            packets = [p for slot in range(40) for p in nodes.send(2, slot, float(slot))]
            publisher.offer(packets)
            assert await wait_for(lambda: len(received) == len(packets), 10.0), (len(received), len(packets))
            # The publisher counts a packet once the broker acknowledged it (QoS 1), which may come
            # after the subscriber already has it.
            assert await wait_for(lambda: publisher.published == len(packets), 10.0), publisher.published
        finally:
            for task in (running, collecting):
                task.cancel()
            await asyncio.gather(running, collecting, return_exceptions=True)
    assert publisher.published == len(packets) and publisher.unpublished == 0
    other = FleetKey(b"another fleet's key!")
    for document in received:
        d: Any = document
        fields = packet_fields_text(SCHEMA, d["node"], d["cell"], d["node_index"], d["seq"], d["ts"],
                                    d["slot"])
        assert key.verify(d["node"], fields, d["mac"]) and not other.verify(d["node"], fields, d["mac"])


def test_a_packet_signed_by_one_node_does_not_verify_as_another() -> None:
    key = FleetKey(bytes(range(32)))
    packet = Packet(1, 3, 7, 12.0, 12)
    document = json.loads(packet.payload(key))
    fields = packet_fields_text(SCHEMA, "c1n3", 1, 3, 7, 12.0, 12)
    assert key.verify("c1n3", fields, document["mac"])
    assert not key.verify("c1n4", fields, document["mac"])
    assert not key.verify("c1n3", packet_fields_text(SCHEMA, "c1n3", 1, 3, 8, 12.0, 12), document["mac"])
    assert key.node_key("c1n3") != key.node_key("c1n4")


@pytest.mark.parametrize(("url", "message"), [
    ("mqtt://h:70000", "the port is not a number in 1..65535"),
    ("mqtt://h:0", "the port is not a number in 1..65535"),
    ("mqtt://h:x", "the port is not a number"),
    ("http://h", "scheme 'http' is not one of"),
    ("mqtt://", "no host"),
    ("mqtt://h/path", "a path or fragment is not supported"),
    ("mqtt://h?colour=red", "unknown option 'colour'"),
    ("mqtt://h?ca=/etc/hostname", "ca, cert, key and insecure need mqtts://"),
    ("mqtts://h?cert=/etc/hostname", "needs both cert= and key="),
    ("mqtts://h?ca=/nowhere.pem", "ca=/nowhere.pem: no such file"),
    ("mqtts://h?ca=/etc/hostname", "the TLS files cannot be used"),
    ("mqtt://:pw@h", "a password needs a username"),
    ("mqtt://u@h?password_file=/nowhere", "password_file=/nowhere"),
    ("mqtt://h a", "spaces or control characters"),
    ("", "empty"),
])
def test_urls_that_cannot_be_used(url: str, message: str) -> None:
    with pytest.raises(ValueError, match="MQTT URL") as error:
        BrokerAddress.parse(url, environ={})
    assert message in str(error.value)


def test_a_password_is_never_shown(tmp_path: Path) -> None:
    address = BrokerAddress.parse("mqtt://alice:s3cr%40t@broker:1884", environ={})
    assert (address.username, address.password) == ("alice", "s3cr@t")
    assert "s3cr" not in address.url and "s3cr" not in repr(address) and "s3cr" not in str(address)
    with pytest.raises(ValueError) as error:
        BrokerAddress.parse("mqtt://alice:hunter2@broker:99999")
    assert "hunter2" not in str(error.value) and "alice:***@broker" in str(error.value)
    secret = tmp_path / "password"
    secret.write_text("from-a-file\n")
    assert BrokerAddress.parse(f"mqtt://broker?username=bob&password_file={secret}").password == "from-a-file"
    from_env = BrokerAddress.parse("mqtt://carol@broker", environ={"FASTORSLOW_MQTT_PASSWORD": "from-env"})
    assert from_env.password == "from-env"
    assert BrokerAddress.parse("mqtt://broker", environ={"FASTORSLOW_MQTT_PASSWORD": "x"}).password is None
