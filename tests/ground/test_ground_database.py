"""The ground database, on both engines: exactly once by (uav, node, seq), migrations, paging, export."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from ground_process import data_message, event_message, slot_message, status_message

from ground.db.database import DatabaseError, open_database
from ground.db.schema import SCHEMA_VERSION
from ground.export import export
from ground.fleet import Fleet
from ground.messages import Packet, parse
from ground.plan import Plan
from policies.world.scenario import load


def test_each_packet_is_stored_once_whatever_arrives_twice(database_url: str) -> None:
    with open_database(database_url) as db:
        db.migrate()
        first = [parse(*data_message("u1", 1, i, 0, slot=4)) for i in range(6)]
        # A second copy inside the batch, and the same (node, seq) from another UAV (a packet of its own).
        outcome = db.store([*first, first[2], parse(*data_message("u2", 1, 2, 0, slot=4))])
        assert (outcome.new_packets, outcome.duplicates) == (7, 1)
        again = db.store(first)  # the broker resends what it never saw acked
        assert (again.new_packets, again.duplicates) == (0, 6)
        assert db.packet_count() == 7 and db.packet_count("u1") == 6
        assert db.query("SELECT COUNT(*) FROM (SELECT DISTINCT uav, node, seq FROM packet) AS d")[0][0] == 7


def test_a_batch_the_database_refuses_stores_nothing_and_the_next_one_only_its_own(database_url: str) -> None:
    with open_database(database_url) as db:
        db.migrate()
        good = [parse(*data_message("u1", 1, i, 0, slot=4)) for i in range(4)]
        assert isinstance(good[0], Packet)
        # A seq beyond BIGINT: both engines refuse it, after the rows before it went in (or to staging).
        refused = Packet("u1", good[0].node, 1, 0, 2**63, 1.0, 4, None, 1.0, good[0].payload)
        with pytest.raises(Exception) as raised:
            db.store([*good[:2], refused])
        assert not isinstance(raised.value, AssertionError)
        assert db.packet_count() == 0
        # Same connection: nothing of the refused batch is left to be inserted with the next one.
        outcome = db.store(good)
        assert (outcome.new_packets, outcome.duplicates) == (4, 0)
        assert db.packet_count() == 4


def test_statuses_slots_and_events_are_stored_and_a_resent_one_not_twice(database_url: str) -> None:
    with open_database(database_url) as db:
        db.migrate()
        records = [parse(*status_message("u1", "online")), parse(*slot_message("u1", 3, speed_level=1)),
                   parse(*event_message("u1", "return_to_charge", phase="resumed"))]
        assert len(db.store(records).new) == 3
        outcome = db.store(records)
        assert (len(outcome.new), outcome.duplicates) == (0, 3)
        assert db.query("SELECT phase FROM uav_event")[0][0] == "resumed"


def test_a_malformed_message_is_quarantined_with_its_reason_and_stops_nothing(database_url: str) -> None:
    with open_database(database_url) as db:
        db.migrate()
        topic, payload = data_message("u1", 1, 0, 0, slot=2)
        bad = json.loads(payload)
        bad["packet"]["node"] = "c9n9"
        outcome = db.store([parse(topic, json.dumps(bad).encode()), parse(topic, b"\x00\xff not json"),
                            parse("fastorslow/uav/u2/data", payload), parse(topic, payload)])
        assert (outcome.new_packets, outcome.quarantined) == (1, 3)
        reasons = [row[0] for row in db.query("SELECT reason FROM quarantine ORDER BY id")]
        assert "make c1n0" in reasons[0] and "not JSON" in reasons[1] and "the topic says 'u2'" in reasons[2]


def test_a_database_of_version_1_is_migrated_to_the_current_one_keeping_its_rows(database_url: str) -> None:
    with open_database(database_url) as db:
        assert db.migrate(target=1) == [1]
        db.store([parse(*data_message("u1", 0, 0, 0, slot=1))])
    with open_database(database_url) as db:
        assert db.schema_version() == 1
        assert db.migrate() == list(range(2, SCHEMA_VERSION + 1))
        assert db.migrate() == []  # applied once
        assert db.packet_count() == 1
        assert db.schema_version() == SCHEMA_VERSION


def test_a_database_newer_than_the_tool_is_refused(database_url: str) -> None:
    with open_database(database_url) as db:
        db.migrate()
        db.query("INSERT INTO schema_version (version, reason, applied_at) VALUES (?, 'future', 0)",
                 [SCHEMA_VERSION + 1])
    with open_database(database_url) as db, pytest.raises(DatabaseError, match="newer than this ground"):
        db.migrate()


def test_packets_page_by_id_cursor_and_by_uav(database_url: str) -> None:
    with open_database(database_url) as db:
        db.migrate()
        db.store([parse(*data_message(uav, 0, i, 0, slot=1)) for i in range(5) for uav in ("a", "b")])
        seen: list[int] = []
        since = 0
        while page := db.packets(uav="a", since=since, limit=2):
            seen += [row["id"] for row in page]
            assert all(row["uav"] == "a" for row in page)
            since = page[-1]["id"]
        assert len(seen) == 5 and seen == sorted(seen)


def test_the_fleet_counts_realized_gain_as_the_companion_does(database_url: str) -> None:
    scenario = load("tiny")
    with open_database(database_url) as db:
        db.migrate()
        # Slots 10 and 11 on the route at levels 0 and 1, slot 12 depleted: d = 3 in slot 10, 1 in 11.
        db.store([parse(*slot_message("u1", 10, speed_level=0, energy=9, along_m=3.0)),
                  parse(*slot_message("u1", 11, speed_level=1, energy=8, along_m=8.0)),
                  parse(*slot_message("u1", 12, kind="depleted", energy=0)),
                  *(parse(*data_message("u1", 1, i, 0, slot=10)) for i in range(3)),
                  parse(*data_message("u1", 1, 0, 1, slot=11)),
                  parse(*event_message("u1", "return_to_charge", phase="charging")),
                  parse(*event_message("u1", "return_to_charge", phase="resumed"))])
        fleet = Fleet.load(db, Plan.of(scenario))
    r, cost = scenario.reward, scenario.uav.energy_cost
    expected = (r.omega + r.w1 * 3 - r.w2 * cost[0] + r.omega + r.w1 * 1 - r.w2 * cost[1]) / 3
    view = fleet.uavs["u1"]
    assert view.realized_gain == pytest.approx(expected)
    assert (view.packets, view.slots, view.charges, view.state) == (4, 3, 1, "route")
    assert fleet.summary()["uavs"]["u1"]["packets"] == 4


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_export_writes_every_packet(database_url: str, tmp_path: Path, fmt: str) -> None:
    import pyarrow.parquet as pq

    with open_database(database_url) as db:
        db.migrate()
        db.store([parse(*data_message("u1", 0, i, 0, slot=1)) for i in range(1200)])
        out = tmp_path / f"packets.{fmt}"
        assert export(db, "packet", fmt, out) == 1200
    if fmt == "csv":
        with out.open() as handle:
            rows = list(csv.DictReader(handle))
    else:
        rows = pq.read_table(out).to_pylist()
    assert len(rows) == 1200
    assert {int(row["node_index"]) for row in rows} == set(range(1200))
    assert isinstance(parse("fastorslow/uav/u1/data", data_message("u1", 0, 0, 0, 1)[1]), Packet)
