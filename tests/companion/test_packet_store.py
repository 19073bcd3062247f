"""The packet store on its own: validation, dedup, atomic batches, forwarded marks, durability."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest
from iot_traffic import packet_payload, packet_topic, traffic

from companion.iot.packet_store import (
    MalformedPacketError,
    PacketStore,
    PacketStoreError,
    Received,
    parse_packet,
)


def received(messages: list[tuple[str, bytes]], at: float = 100.0) -> list[Received]:
    return [Received(topic, payload, at) for topic, payload in messages]


def test_parses_a_packet_of_the_contract() -> None:
    packet = parse_packet(packet_topic(2, 5), packet_payload(2, 5, seq=7, slot=40))
    assert (packet.node, packet.cell, packet.node_index, packet.seq, packet.slot, packet.ts) == (
        "c2n5", 2, 5, 7, 40, 7.0)


@pytest.mark.parametrize(("change", "reason"), [
    ({"schema": "fast-or-slow/iot-packet/2"}, "field 'schema' must be 'fast-or-slow/iot-packet/1'"),
    ({"seq": -1}, "field 'seq' must be ≥ 0, got -1"),
    ({"seq": True}, "field 'seq' must be an integer, got True"),
    ({"slot": 1.5}, "field 'slot' must be an integer, got 1.5"),
    ({"ts": "noon"}, "field 'ts' must be a finite number, got 'noon'"),
    ({"node": "c2n6"}, "field 'node' is 'c2n6', but cell 2 and node_index 5 make c2n5"),
    ({"cell": None}, "field 'cell' must be an integer, got None"),
])
def test_says_what_is_wrong_with_a_payload(change: dict[str, object], reason: str) -> None:
    document = json.loads(packet_payload(2, 5, seq=7))
    document.update(change)
    with pytest.raises(MalformedPacketError) as error:
        parse_packet(packet_topic(2, 5), json.dumps(document).encode())
    assert str(error.value).startswith(reason)


def test_nan_timestamps_and_mismatched_topics_are_refused() -> None:
    with pytest.raises(MalformedPacketError, match="'ts' must be a finite number"):
        parse_packet(packet_topic(0, 0), packet_payload(0, 0, 0).replace(b'"ts": 0.0', b'"ts": NaN'))
    with pytest.raises(MalformedPacketError, match="does not match cell 0, node_index 0"):
        parse_packet(packet_topic(1, 0), packet_payload(0, 0, 0))


def test_dedup_by_node_and_seq_and_quarantine_in_one_batch(tmp_path: Path) -> None:
    messages = traffic(10)
    with PacketStore(tmp_path / "p.sqlite") as store:
        outcome = store.store(received(messages + messages[:3] + [(packet_topic(0, 0), b"{}")]))
        assert (len(outcome.new), outcome.duplicates, outcome.quarantined) == (10, 3, 1)
        assert store.store(received(messages[5:])).duplicates == 5
        assert store.count() == 10 and store.count_quarantined() == 1
        assert store.quarantined()[0].reason.startswith("field 'schema' must be")


def test_a_store_that_cannot_write_fails_the_whole_batch(tmp_path: Path) -> None:
    """The disk failing (here: every insert into either table refused): nothing of the batch stays,
    so that the collector acknowledges nothing and the broker resends it all."""
    path = tmp_path / "p.sqlite"
    with PacketStore(path) as store:
        other = sqlite3.connect(path, isolation_level=None)
        # The 4th insert of the batch fails inside SQLite, and so would its quarantine.
        other.execute("CREATE TRIGGER refuse BEFORE INSERT ON packet WHEN NEW.node = 'c1n0' "
                      "BEGIN SELECT RAISE(ABORT, 'refused'); END")
        other.execute("CREATE TRIGGER refuse_too BEFORE INSERT ON quarantine "
                      "BEGIN SELECT RAISE(ABORT, 'refused as well'); END")
        with pytest.raises(sqlite3.IntegrityError, match="refused"):
            store.store(received(traffic(10)))
        assert store.count() == 0 and store.count_quarantined() == 0
        other.execute("DROP TRIGGER refuse")
        other.execute("DROP TRIGGER refuse_too")
        other.close()
        assert len(store.store(received(traffic(10))).new) == 10


def test_a_packet_the_store_refuses_is_quarantined_and_the_rest_stored(tmp_path: Path) -> None:
    """One packet SQLite will not take (a poison packet) must not hold the batch, or every batch
    after it, hostage: it is quarantined with its bytes and counted as unstored."""
    path = tmp_path / "p.sqlite"
    with PacketStore(path) as store:
        other = sqlite3.connect(path, isolation_level=None)
        other.execute("CREATE TRIGGER refuse BEFORE INSERT ON packet WHEN NEW.node = 'c1n0' "
                      "BEGIN SELECT RAISE(ABORT, 'refused'); END")
        messages = traffic(10)
        outcome = store.store(received(messages))
        refused = [payload for topic, payload in messages if topic == packet_topic(1, 0)]
        assert (len(outcome.new), outcome.unstored, outcome.kinds) == (10 - len(refused), len(refused),
                                                                       {"store": len(refused)})
        assert store.count() == 10 - len(refused)
        assert [q.payload for q in store.quarantined()] == refused
        assert "the store refused the packet (refused)" in store.quarantined()[0].reason
        other.close()


def test_the_quarantine_is_bounded_but_every_refusal_counted(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import companion.iot.packet_store as packet_store

    monkeypatch.setattr(packet_store, "MAX_QUARANTINE_ROWS", 5)
    with PacketStore(tmp_path / "p.sqlite") as store:
        junk = [Received("fastorslow/iot/0/0", b"x" * 5000, 1.0)] * 3 + [Received("a/b", b"{}", 1.0)] * 9
        outcome = store.store(junk)
        assert outcome.kinds == {"size": 3, "topic": 9} and outcome.quarantined == 12
        assert store.count_quarantined() == 12 and store.quarantine_counts() == {"size": 3, "topic": 9}
        kept = store.quarantined()
        assert len(kept) == 5 and all(len(q.payload) <= packet_store.MAX_KEPT_BYTES for q in kept)


def test_forwarded_marks_and_waiting_order(tmp_path: Path) -> None:
    with PacketStore(tmp_path / "p.sqlite") as store:
        store.store(received(traffic(8)))
        waiting = store.waiting(limit=5)
        assert [w.id for w in waiting] == sorted(w.id for w in waiting) and len(waiting) == 5
        assert store.mark_forwarded([w.id for w in waiting[:3]], at=123.0) == 3
        assert store.mark_forwarded([waiting[0].id]) == 0  # already marked: not again
        assert store.count_forwarded() == 3 and store.count_waiting() == 5
        assert store.waiting(limit=100)[0].id == waiting[3].id
        assert [p.forwarded_at for p in store.packets()][:4] == [123.0, 123.0, 123.0, None]


def test_what_was_stored_is_there_after_reopening(tmp_path: Path) -> None:
    path = tmp_path / "p.sqlite"
    messages = traffic(12)
    with PacketStore(path) as store:
        store.store(received(messages))
    with PacketStore(path) as store:
        assert {(p.packet.topic, p.packet.payload) for p in store.packets()} == set(messages)
        assert store.store(received(messages)).duplicates == 12
        assert sqlite3.connect(path).execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_refuses_a_file_that_is_not_a_packet_store(tmp_path: Path) -> None:
    path = tmp_path / "notes.txt"
    path.write_text("these are not packets\n" * 100)
    with pytest.raises(PacketStoreError, match=r"notes\.txt: not a packet store"):
        PacketStore(path)
    newer = tmp_path / "newer.sqlite"
    sqlite3.connect(newer).execute("PRAGMA user_version = 9")
    with pytest.raises(PacketStoreError, match="packet store version 9"):
        PacketStore(newer)
