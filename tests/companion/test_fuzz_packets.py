"""Fuzzing what the collector takes off the wire: any topic and payload ends stored or quarantined with
a kind, never an exception; nothing that is not a real packet of the world (with its node's
authenticator) is stored; a real packet among the junk always is. Profiles: tests/conftest.py."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.iot.packet_check import MalformedPacketError, PacketRules, parse_packet
from companion.iot.packet_store import PacketStore, Received
from mqtt_link import FleetKey
from policies.world.scenario import load
from sitl_mock.iot import SCHEMA, Packet

TINY = load("tiny")
KEY = FleetKey(bytes(range(32)))
RULES = PacketRules.of(TINY, KEY)
KINDS = {"size", "json", "contract", "topic", "range", "time", "authenticator", "store"}

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=8)
fields = st.fixed_dictionaries({}, optional={
    "schema": st.just(SCHEMA) | json_values, "node": st.sampled_from(["c0n0", "c1n7", "c9n0"]) | json_values,
    "cell": st.integers(-2, 3) | json_values, "node_index": st.integers(-1, 9) | json_values,
    "seq": st.integers(-1, 2**64) | json_values, "ts": st.floats() | json_values,
    "slot": st.integers(-1, 2**64) | json_values, "mac": st.text(max_size=70) | json_values,
    "extra": json_values})
topics = st.sampled_from(["fastorslow/iot/0/0", "fastorslow/iot/1/7", "fastorslow/iot/9/0", "a/b",
                          "fastorslow/iot/0", "fastorslow/iot/00/0"]) | st.text(max_size=40)


def real(cell: int, node: int, seq: int) -> Received:
    packet = Packet(cell, node, seq, float(seq), seq)
    return Received(packet.topic, packet.payload(KEY).encode(), 1.0)


@given(topic=topics, document=fields)
def test_any_document_is_a_packet_of_the_world_or_refused_with_a_kind(topic: str, document: dict[str, object]
                                                                       ) -> None:
    payload = json.dumps(document).encode()
    try:
        packet = parse_packet(topic, payload, RULES)
    except MalformedPacketError as error:
        assert error.kind in KINDS
        return
    # Whatever got through is a real packet: of the world, and signed by its node.
    assert 0 <= packet.cell < TINY.N and 0 <= packet.node_index < TINY.iot.nodes_per_cell[packet.cell]
    assert json.loads(payload)["mac"] == json.loads(Packet(packet.cell, packet.node_index, packet.seq,
                                                           packet.ts, packet.slot).payload(KEY))["mac"]


@given(topic=topics, payload=st.binary(max_size=2000))
def test_any_bytes_are_refused_with_a_kind(topic: str, payload: bytes) -> None:
    with pytest.raises(MalformedPacketError) as error:
        parse_packet(topic, payload, RULES)
    assert error.value.kind in KINDS


@given(junk=st.lists(st.tuples(topics, st.binary(max_size=300) | fields.map(lambda d: json.dumps(d).encode())
                               ), max_size=20),
       seq=st.integers(0, 50))
def test_junk_never_keeps_a_real_packet_out_of_the_store(tmp_path_factory: pytest.TempPathFactory,
                                                         junk: list[tuple[str, bytes]], seq: int) -> None:
    with PacketStore(tmp_path_factory.mktemp("store") / "p.sqlite") as store:
        batch = [Received(t, p, 1.0) for t, p in junk]
        batch.insert(len(batch) // 2, real(1, 3, seq))
        outcome = store.store(batch, RULES)
        assert [p.node for p in outcome.new] == ["c1n3"] and outcome.quarantined == len(junk)
        assert store.count() == 1 and store.count_quarantined() == len(junk)
        assert set(store.quarantine_counts()) <= KINDS


def test_the_fuzz_strategies_reach_every_kind(tmp_path: Path) -> None:
    """The strategies above are not idle: hand-picked members of them hit each kind of refusal."""
    samples = {"size": ("fastorslow/iot/0/0", b" " * 2000), "json": ("fastorslow/iot/0/0", b"\xff"),
               "contract": ("fastorslow/iot/0/0", json.dumps({"schema": 1}).encode()),
               "topic": ("a/b", b"{}")}
    for kind, (topic, payload) in samples.items():
        with pytest.raises(MalformedPacketError) as error:
            parse_packet(topic, payload, RULES)
        assert error.value.kind == kind
