"""The JSON API and the live feed of a real `ground serve`, over HTTP."""

from __future__ import annotations

import json
from collections.abc import Callable

import httpx
from ground_process import (
    GROUND_BROKER,
    GroundProcess,
    data_message,
    event_message,
    publish,
    slot_message,
    status_message,
    wait_until,
)
from mqtt_broker import MosquittoBroker


def test_summary_and_packets_pages_say_what_the_database_holds(
    database_url: str, mosquitto_factory: Callable[..., MosquittoBroker],
    ground_factory: Callable[..., GroundProcess],
) -> None:
    broker = mosquitto_factory(extra=GROUND_BROKER)
    ground = ground_factory(broker.url, database_url, extra=["--scenario", "tiny"])
    publish(broker.port, [status_message("u1", "online"), status_message("u2", "online"),
                          slot_message("u1", 5, speed_level=0, energy=10, along_m=2.0),
                          event_message("u1", "return_to_charge", phase="resumed"),
                          *(data_message("u1", 1, n, 0, slot=5) for n in range(8)),
                          *(data_message("u2", 0, n, s, slot=s) for n in range(4) for s in range(50))])
    api = httpx.Client(base_url=ground.url, timeout=10)

    def summary() -> dict[str, object]:
        document: dict[str, object] = api.get("/api/summary").json()
        return document

    wait_until(lambda: summary()["packets_total"] == 208, 30, "208 packets in the summary")
    uavs = summary()["uavs"]
    assert isinstance(uavs, dict)
    assert set(uavs) == {"u1", "u2"}
    u1 = uavs["u1"]
    assert {k: u1[k] for k in ("packets", "slots", "charges", "status")} == {
        "packets": 8, "slots": 1, "charges": 1, "status": "online"}
    assert u1["realized_gain"] == 5.0 + 8 - 0.5 * 1  # tiny: Ω + w1·d − w2·m_0 over one slot
    assert uavs["u2"]["packets"] == 200 and uavs["u2"]["realized_gain"] is None  # no slot flown
    ids: list[int] = []
    cursor: int | None = 0
    while cursor is not None:
        page = api.get("/api/packets", params={"uav": "u2", "since": cursor, "limit": 64}).json()
        ids += [p["id"] for p in page["packets"]]
        assert all(p["uav"] == "u2" for p in page["packets"])
        cursor = page["next"]
    assert len(ids) == len(set(ids)) == 200 and ids == sorted(ids)
    for bad in ({"since": "x"}, {"limit": "0"}, {"limit": "100000"}, {"uav": "a/#"}):
        response = api.get("/api/packets", params=bad)
        assert response.status_code == 400 and "error" in response.json()
    assert "fast-or-slow ground station" in api.get("/").text


def test_the_live_feed_sends_a_new_snapshot_when_a_packet_is_stored(
    mosquitto_factory: Callable[..., MosquittoBroker], ground_factory: Callable[..., GroundProcess],
    tmp_path: object,
) -> None:
    broker = mosquitto_factory(extra=GROUND_BROKER)
    ground = ground_factory(broker.url, f"sqlite:///{tmp_path}/g.sqlite")
    with httpx.stream("GET", f"{ground.url}/api/live", timeout=30) as stream:
        lines = stream.iter_lines()
        first = json.loads(next(line for line in lines if line.startswith("data: "))[6:])
        assert first["fleet"]["packets_total"] == 0
        publish(broker.port, [data_message("u7", 0, 0, 0, slot=1)])
        snapshot = json.loads(next(line for line in lines if line.startswith("data: "))[6:])
    assert snapshot["uavs"]["u7"]["packets"] == 1 and snapshot["fleet"]["packets_total"] == 1
