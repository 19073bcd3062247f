"""Issue 12's hostile traffic mid-collection, through a real mosquitto: poison, oversized, out-of-range,
forged and spoofed packets among real ones. Every real packet is stored; none of the fakes is stored
or counted; each refusal is quarantined and counted by kind; the next packet is never blocked."""

from __future__ import annotations

import json
import sqlite3
from collections import Counter
from pathlib import Path

import aiomqtt
from mqtt_broker import MosquittoBroker
from waiting import wait_for

from companion.iot.broker import Backoff, settle
from companion.iot.collector import IotCollector
from companion.iot.packet_check import PacketRules
from companion.iot.packet_store import PacketStore
from mqtt_link import FleetKey
from policies.world.scenario import load
from sitl_mock.iot import SCHEMA, Packet

TINY = load("tiny")  # 2 cells of 8 nodes, slots of 1 s
KEY = FleetKey(bytes(range(32)))
Message = tuple[str, bytes]


def quick() -> Backoff:
    return Backoff(first=0.05, longest=0.3)


def real(cell: int, node: int, seq: int, slot: int, key: FleetKey | None = KEY) -> Message:
    packet = Packet(cell, node, seq, float(slot), slot)
    return packet.topic, packet.payload(key).encode()


def forged(cell: int, node: int, seq: int, slot: int, **changes: object) -> Message:
    document: dict[str, object] = {"schema": SCHEMA, "node": f"c{cell}n{node}", "cell": cell,
                                   "node_index": node, "seq": seq, "ts": float(slot), "slot": slot}
    document.update({key.removeprefix("set_"): value for key, value in changes.items()})
    return f"fastorslow/iot/{cell}/{node}", json.dumps(document).encode()


async def publish(broker: MosquittoBroker, messages: list[Message], client_id: str) -> None:
    """Each message with QoS 1, in order, from one client (so the broker delivers them in order)."""
    client = aiomqtt.Client(broker.host, broker.port, identifier=client_id, timeout=10,
                            protocol=aiomqtt.ProtocolVersion.V311)
    try:
        async with client:
            for topic, payload in messages:
                await client.publish(topic, payload, qos=1)
    finally:
        settle(client)


async def test_hostile_packets_mid_flight_store_every_real_one_and_count_no_fake(
        mosquitto: MosquittoBroker, tmp_path: Path) -> None:
    reals = [real(cell, node, seq, slot=10 * seq + cell) for seq in range(3) for cell in range(2)
             for node in range(8)]
    # Spoofers who may publish on the broker but hold no node key, ahead of the real packets they copy.
    spoofed = [forged(cell, node, seq, 10 * seq + cell) for seq in range(3) for cell in range(2)
               for node in range(8)]
    spoofed += [forged(0, 1, 0, 0, mac="00" * 32), forged(1, 2, 0, 1, mac=json.loads(reals[0][1])["mac"])]
    hostile = {
        "contract": [forged(0, 1, 2**64, 20), forged(0, 1, 5, 20, ts=float("nan")), forged(0, 1, -1, 20),
                     forged(0, 2, 0, 0, extra="x"), forged(0, 3, 0, 0, set_cell=True),
                     forged(0, 3, 0, 0, schema=1)],
        "size": [("fastorslow/iot/0/0", b"[" * 100_000),
                 forged(0, 4, 0, 0, extra="x" * 5_000_000)],
        "json": [("fastorslow/iot/0/0", b"\xff\xfe not json"), ("fastorslow/iot/0/0", b"[[[[1]]]]"),
                 ("fastorslow/iot/0/0", b"[]")],
        "range": [forged(999, 0, 0, 0), forged(1, 8, 0, 0), forged(0, 123456789, 0, 0)],
        "topic": [("fastorslow/iot/0", b"{}"), ("fastorslow/iot/0/1", forged(1, 1, 0, 0)[1])],
        "time": [forged(0, 5, 9, 9, ts=500.0)],
        "authenticator": spoofed,
    }
    poison_payload = real(1, 7, 1, 11)[1]  # a real packet the store will refuse
    with PacketStore(tmp_path / "packets.sqlite") as store:
        breaker = sqlite3.connect(tmp_path / "packets.sqlite", isolation_level=None)
        breaker.execute("CREATE TRIGGER poison BEFORE INSERT ON packet "
                        "WHEN NEW.node = 'c1n7' AND NEW.seq = 1 BEGIN SELECT RAISE(ABORT, 'poison'); END")
        breaker.close()
        collector = IotCollector(store, mosquitto.url, client_id="t-hostile", backoff=quick(),
                                 rules=PacketRules.of(TINY, KEY))
        collector.start()
        assert await collector.wait_subscribed(5)
        # Every fake once, the spoofers first (ahead of the real packets they copy); then each real
        # packet followed by a small fake, so that a refusal is always next to a real packet.
        small = [(kind, m) for kind, ms in hostile.items() if kind != "authenticator" for m in ms
                 if len(m[1]) < 1000]
        between = [small[i % len(small)] for i in range(len(reals))]
        sent = [(kind, m) for kind, ms in hostile.items() for m in ms]
        await publish(mosquitto, [m for _, m in sent] + [m for r, f in zip(reals, between, strict=True)
                                                         for m in (r, f[1])], "t-nodes-1")
        expected = Counter(kind for kind, _ in sent + between) + Counter({"store": 1})
        total = sum(expected.values()) + len(reals) - 1
        done = await wait_for(lambda: collector.stored_count() + collector.quarantined_count() >= total, 20)
        assert done, collector.quarantine_counts()
        await collector.stop()
        stored = {(p.packet.topic, p.packet.payload) for p in store.packets()}
        assert stored == set(reals) - {("fastorslow/iot/1/7", poison_payload)}
        assert collector.unstored_count() == 1 and collector.duplicate_count() == 0
        counts = collector.quarantine_counts()
        assert counts == dict(expected) and counts["authenticator"] == len(spoofed)
        assert store.quarantine_counts() == counts
        # d counts the real packets only: one per node in each of its slots.
        for seq in range(3):
            for cell in range(2):
                lost = 1 if (cell, seq) == (1, 1) else 0
                assert collector.packets_in_slot(10 * seq + cell) == 8 - lost
        # No quarantined payload is kept past its limit.
        assert all(len(q.payload) <= 2048 for q in store.quarantined())

        # The poison packet was acknowledged: a collector with the same session id gets the next ones.
        nxt = [real(0, node, 9, 90) for node in range(8)] + [real(1, 0, 9, 91), real(1, 1, 9, 91)]
        again = IotCollector(store, mosquitto.url, client_id="t-hostile", backoff=quick(),
                             rules=PacketRules.of(TINY, KEY))
        again.start()
        assert await again.wait_subscribed(5)
        await publish(mosquitto, nxt, "t-nodes-2")
        assert await wait_for(lambda: again.stored_count() == 10, 10), again.quarantine_counts()
        await again.stop()
        assert again.quarantined_count() == 0


async def test_without_a_key_the_world_and_the_clock_still_bound_what_counts(
        mosquitto: MosquittoBroker, tmp_path: Path) -> None:
    """No fleet key (an unauthenticated deployment): a forger can pass for a node, but cannot claim a
    slot ahead of the autopilot's, a cell or node that does not exist, or a second packet of a node in
    one slot that counts."""
    with PacketStore(tmp_path / "packets.sqlite") as store:
        collector = IotCollector(store, mosquitto.url, client_id="t-clock", backoff=quick(),
                                 rules=PacketRules.of(TINY))
        collector.follow_clock(lambda: 50)
        collector.start()
        assert await collector.wait_subscribed(5)
        messages = [real(1, 0, 0, 49, key=None), real(1, 1, 0, 52, key=None),  # now and 2 ahead: plausible
                    real(1, 2, 0, 53, key=None), real(1, 3, 0, 5000, key=None),  # ahead: refused
                    real(1, 4, 0, 3, key=None),  # long past (the broker held it): stored
                    real(1, 0, 1, 49, key=None)]  # node c1n0 again in slot 49: stored, not counted
        await publish(mosquitto, messages, "t-forger")
        assert await wait_for(lambda: collector.stored_count() + collector.quarantined_count() == 6, 10)
        await collector.stop()
        assert collector.quarantine_counts() == {"time": 2}
        assert collector.stored_count() == 4
        assert [collector.packets_in_slot(s) for s in (49, 52, 53, 3)] == [1, 1, 0, 1]
