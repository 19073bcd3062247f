"""Faults while the companion flies the mock.

A link drop, a broker outage, a GPS glitch, the battery unknown, telemetry that stops.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import pytest
from companion_process import CompanionProcess, wait_until
from mock_autopilot import MockAutopilot
from mqtt_broker import MosquittoBroker
from mqtt_listener import MqttListener

from companion.flight.state_mapping import ENERGY_TOLERANCE_UNITS
from companion.ports import free_port
from policies.world.scenario import load

pytestmark = pytest.mark.e2e

SPEEDUP = 5.0
# Tiny's battery affords three or four slots on the route, and a fault meant for them is sent once
# the test has seen the companion fly there: at speedup 5 those slots last 0.2 s of wall time each,
# less than a loaded machine may take to poll the mock and send the fault (which then fell on the
# depleted slot, or after it: the link dropped while the companion flew home, and it ended at the
# failsafe's POSCTL as a takeover). In real time the route's slots leave it seconds.
ROUTE_FAULT_SPEEDUP = 1.0


def test_a_link_drop_and_a_broker_outage_lose_no_packet(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    mosquitto_factory: Callable[..., MosquittoBroker], tiny_policy: Path,
) -> None:
    broker = mosquitto_factory(persistence=True)  # keeps the companion's session across a restart
    ground = mosquitto_factory()  # where the companion forwards what it stored
    port = free_port()
    companion = companion_factory(port, tiny_policy, mqtt=broker.url,
                                  extra=["--keep-collecting", "--ground-mqtt", ground.url])
    # PX4's own 1 s COM_OF_LOSS_T (world time), so that the 2 s link drop below trips the failsafe.
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny", speedup=SPEEDUP,
                                  seed=5, mqtt=broker.url, extra=["--param", "COM_OF_LOSS_T=1"])
    wait_until(lambda: len(companion.route_slots()) >= 3, timeout=30, what="three slots on the route")
    # The broker goes away until the outage has cost the nodes a publish (the vehicle may be charging,
    # drawing nothing, for a while), and comes back.
    broker.stop()
    wait_until(lambda: mock.status()["packets_unpublished"] > 0, timeout=30,
               what="a packet drawn while the broker was down")
    broker.restart()
    # Enough packets after the outage, while the companion flies its slots: how many a given wall time
    # brings depends on the load (slots spent charging, in the sparse cell).
    wait_until(lambda: mock.status()["packets_published"] > 20 and len(companion.route_slots()) >= 6,
               timeout=30, what="packets again after the outage")
    # The MAVLink link drops for 2 s of world time while the companion flies the route in OFFBOARD
    # (not while it lands, charges or takes off: no failsafe would trip then; the mock waits for that
    # state itself, however late the test is): the autopilot's offboard failsafe takes the vehicle
    # (POSCTL); the companion lets go, says the link was lost, and goes on collecting.
    assert mock.control({"fault": "link_drop", "when": "offboard_over_route", "duration_s": 2.0})["ok"]
    wait_until(lambda: "the link was lost for" in companion.stderr(),
               timeout=15, what="the companion to let go after the link drop")
    assert mock.events("offboard_lost"), "the link drop did not trip the offboard failsafe"
    time.sleep(1.0)
    # Stop the nodes, let the last publishes be acknowledged, stop the mock.
    assert mock.control({"fault": "iot_stop"})["ok"]
    time.sleep(1.0)
    published = mock.stop()
    assert published is not None
    assert published["packets_published"] > 20
    assert published["packets_unpublished"] > 0  # the outage really cost the mock some publishes
    store = companion.store
    wait_until(lambda: stored_rows(store) >= published["packets_published"], timeout=10,
               what="the store to hold every published packet")
    wait_until(lambda: stored_rows(store, forwarded=True) >= published["packets_published"], timeout=10,
               what="every stored packet to be forwarded to the ground broker")
    companion.terminate()
    assert companion.wait(timeout=10) == 3  # the flight ended on the lost link, in the autopilot's hands
    assert companion.summary()["outcome"] == "telemetry_lost"
    summary = companion.summary()
    assert summary["packets_stored"] == published["packets_published"]
    assert stored_rows(store) == published["packets_published"]

@pytest.mark.parametrize("drop_s", [2.0, 30.0], ids=["back-after-2s", "gone-30s"])
def test_a_link_drop_flying_to_the_station_is_a_lost_link_not_a_takeover(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    mosquitto: MosquittoBroker, tiny_policy: Path, drop_s: float,
) -> None:
    """The link drops while the companion flies the charge's transit to the station (OFFBOARD, off the
    route): PX4's offboard failsafe takes the vehicle (POSCTL with RC, COM_OBL_RC_ACT 0). Whether the
    link comes back (2 s: the companion then sees POSCTL right after the gap) or not (30 s: three slots
    without telemetry), the companion says the link was lost, not that a pilot took over, commands
    nothing after, and loses no packet."""
    port = free_port()
    ground = MqttListener(mosquitto.url, "fastorslow/uav/home/#")
    try:
        companion = companion_factory(port, tiny_policy, mqtt=mosquitto.url, extra=["--uav-id", "home"])
        # Real time, so that the 3 s transit leaves the test time to see it begin; PX4's own 1 s
        # COM_OF_LOSS_T, so that the link drop trips the failsafe during it.
        mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny",
                                      speedup=ROUTE_FAULT_SPEEDUP, seed=13, mqtt=mosquitto.url,
                                      extra=["--param", "COM_OF_LOSS_T=1"])
        wait_until(lambda: any(r["kind"] == "depleted" for r in companion.slots()), timeout=60,
                   what="the companion leaving the route for the station")
        drop = mock.control({"fault": "link_drop", "duration_s": drop_s})
        assert drop["ok"]
        # The failsafe's POSCTL may hover within radio range of the route, where the nodes go on
        # sending after the companion has ended: they stop a second of world time into the drop, a
        # second at least before the companion can end (the link back at 2 s, or three slots
        # without telemetry), so that every packet published is one it was there to store.
        assert mock.control({"fault": "iot_stop", "at": drop["t"] + 1.0})["ok"]
        assert companion.wait(timeout=30) == 3, companion.stderr()[-3000:]
        summary = companion.summary()
        assert summary["outcome"] == "telemetry_lost"
        # The failsafe tripped in the transit (offboard loss is only judged in OFFBOARD: not after LAND).
        lost = mock.events("offboard_lost")
        assert len(lost) == 1 and lost[0]["action"] == "position", lost
        depleted_t = next(r["autopilot_time_s"] for r in companion.slots() if r["kind"] == "depleted")
        assert lost[0]["t"] > depleted_t
        assert not mock.events("landed")
        # Nothing commanded after the failsafe (no HOLD either): the vehicle stays in the autopilot's POSCTL.
        time.sleep(1.0)
        after = [e for e in mock.events("mode") if e["t"] >= lost[0]["t"]]
        assert [(e["to"], e["source"]) for e in after] == [("POSCTL", "failsafe")], after
        assert mock.status()["mode"] == "POSCTL"
        # What a ground station heard: the link lost, no takeover, the flight's end saying so.
        time.sleep(0.5)
    finally:
        ground.stop()
    kinds = [e["kind"] for e in ground.on("event")]
    assert "pilot_takeover" not in kinds and "disarmed" not in kinds, kinds
    link_lost = [e for e in ground.on("event") if e["kind"] == "link_lost"]
    assert len(link_lost) == 1, link_lost
    if drop_s < 3.0:  # back before the companion gave up: it saw the failsafe's mode after the gap
        assert link_lost[0]["mode"] == "posctl" and link_lost[0]["gap_s"] >= 1.0, link_lost
    phases = [e["phase"] for e in ground.on("event") if e["kind"] == "return_to_charge"]
    assert phases == ["to_station"]
    ends = [e for e in ground.on("event") if e["kind"] == "flight_end"]
    assert [e["outcome"] for e in ends] == ["telemetry_lost"]
    # Every packet the nodes published is in the store.
    published = mock.stop()
    assert published is not None and published["packets_published"] > 0
    assert summary["packets_stored"] == published["packets_published"]
    assert stored_rows(companion.store) == published["packets_published"]

def test_a_link_drop_that_trips_the_failsafe_is_not_undone_by_the_companions_setpoints(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    tiny_policy: Path,
) -> None:
    """PX4's offboard-loss failsafe clears on the first setpoints that reach it again and puts the
    vehicle back in OFFBOARD (the mock does the same, docs/sitl_mock.md). The link drops for longer
    than COM_OF_LOSS_T while the companion flies the route: the failsafe takes the vehicle (POSCTL), and
    once the link is back not one setpoint of the companion's reaches the vehicle (neither from stale
    telemetry nor MAVSDK's re-send of the last one): it stays in POSCTL, and the flight ends on the
    lost link."""
    port = free_port()
    companion = companion_factory(port, tiny_policy)
    # PX4's own 1 s COM_OF_LOSS_T (world time): the 2 s drop trips the failsafe. Real time, so that a
    # slot leaves a loaded machine a second to send the request in.
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny",
                                  speedup=ROUTE_FAULT_SPEEDUP, seed=17, extra=["--param", "COM_OF_LOSS_T=1"])
    wait_until(lambda: len(companion.route_slots()) >= 1, timeout=30, what="a slot on the route")
    # Half a slot after the first slot on the route, in the mock's world time, and (judged by the mock)
    # while it flies the route in OFFBOARD: tiny's battery affords three or four slots there, and the
    # drop ends before the companion would give up on a silence (STALE_SLOTS_TO_GIVE_UP slots).
    slot_s = load("tiny").uav.slot_s
    drop_at, drop_s = (companion.route_slots()[0]["slot"] + 0.5) * slot_s, 2.0
    assert mock.control({"fault": "link_drop", "at": drop_at, "when": "offboard_over_route",
                         "duration_s": drop_s})["ok"]
    assert companion.wait(timeout=60) == 3, companion.stderr()[-3000:]
    assert companion.summary()["outcome"] == "telemetry_lost"
    drop = next(e for e in mock.events("fault") if e["fault"] == "link_drop")
    back_t = drop["t"] + drop_s
    lost = mock.events("offboard_lost")
    assert len(lost) == 1 and lost[0]["action"] == "position", lost
    assert drop["t"] < lost[0]["t"] < back_t  # tripped by the drop, in OFFBOARD
    # Long enough after the link is back for setpoints to have come, and for the failsafe to trip
    # again had they taken the vehicle back (COM_OF_LOSS_T after the last).
    wait_until(lambda: mock.status()["t"] > back_t + 3.0, timeout=30, what="3 s of world time after the drop")
    modes = [(e["to"], e["source"]) for e in mock.events("mode") if e["t"] >= lost[0]["t"]]
    assert modes == [("POSCTL", "failsafe")], modes  # never back in OFFBOARD
    status = mock.status()
    assert status["mode"] == "POSCTL" and status["armed"]
    assert status["setpoints_received"] == drop["setpoints_received"]  # none after the drop
    assert "the link was lost for" in companion.stderr()  # a lost link, not a pilot's takeover


def stored_rows(store: Path, *, forwarded: bool = False) -> int:
    from companion.iot.packet_store import PacketStore

    if not store.exists():
        return 0
    with PacketStore(store) as packets:
        return packets.count_forwarded() if forwarded else packets.count()

def test_a_position_that_jumps_is_never_flown_on_the_vehicle_is_handed_to_hold(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    tiny_policy: Path,
) -> None:
    port = free_port()
    companion = companion_factory(port, tiny_policy)
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny",
                                  speedup=ROUTE_FAULT_SPEEDUP, seed=6)
    wait_until(lambda: len(companion.route_slots()) >= 1, timeout=30, what="a slot on the route")
    # The reported position jumps 30 m north for 5 s of world time, from half a slot after the first
    # slot on the route (the mock's time: the next slot is read glitched, whenever the test gets
    # here); the vehicle itself does not move.
    at_s = (companion.route_slots()[0]["slot"] + 0.5) * load("tiny").uav.slot_s
    assert mock.control({"fault": "gps_glitch", "at": at_s, "north_m": 30.0, "duration_s": 5.0})["ok"]
    assert companion.wait(timeout=10) == 3
    assert companion.summary()["outcome"] == "position_jump"
    glitch_t = next(e["t"] for e in mock.events("fault") if e["fault"] == "gps_glitch")
    hold = [e for e in mock.events("mode") if e["to"] == "HOLD" and e["t"] > glitch_t]
    assert hold and hold[0]["source"] == "command"
    time.sleep(2.0)
    # The true vehicle stayed on its route: it was never steered by the glitched position.
    after = [r for r in mock.truth("slot") if r["t"] >= glitch_t]
    assert after and max(r["cross_m"] for r in after) < 3.0

def test_an_unknown_battery_is_flown_on_the_models_prediction_and_said_so(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    tiny_policy: Path,
) -> None:
    port = free_port()
    companion = companion_factory(port, tiny_policy, extra=["--slots", "9"])
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny",
                                  speedup=ROUTE_FAULT_SPEEDUP, seed=9)
    wait_until(lambda: len(companion.route_slots()) >= 1, timeout=30, what="a slot on the route")
    # Blind from half a slot after the first slot on the route, in the mock's world time (when the
    # test gets there does not matter): the next two slots are read blind on the route, and the one
    # after (tiny's battery affords three or four) too, where it may leave for the station. Another
    # second covers a test that sends the request late on a loaded machine.
    first = companion.route_slots()[0]
    slot_s = load("tiny").uav.slot_s
    assert mock.control({"fault": "battery_unknown", "at": (first["slot"] + 0.5) * slot_s,
                         "duration_s": 4.0 * slot_s})["ok"]
    assert companion.wait(timeout=60) == 0, companion.stderr()[-2000:]
    truth = {r["slot"]: r for r in mock.truth("slot")}
    records = companion.slots()
    blind = [r for r in records if "battery_unknown" in r["faults"]]
    assert len([r for r in blind if r["kind"] == "route"]) >= 1 and len(blind) >= 2, records
    # The first slot on the route is read from the battery, with no prediction to settle it.
    assert first["energy"] == truth[first["slot"]]["energy_units"]
    costs = load("tiny").uav.energy_cost
    before = {r["slot"] + 1: r for r in records if r["kind"] == "route"}
    for record in blind:
        assert not truth[record["slot"]]["battery_reported"]
        if record["kind"] == "route":
            # Flown on the model's prediction: the last slot's energy less its level's cost ...
            last = before[record["slot"]]
            assert record["energy"] == last["energy"] - costs[last["speed_level"]]
            # ... which the battery, had it been read, would have let stand: the model's e stands
            # for a true energy in [e, e + 1), so a battery a hair under a unit boundary reads one
            # less (companion.flight.state_mapping.energy_from_battery).
            true_energy = truth[record["slot"]]["energy_units"]
            assert abs(record["energy"] - true_energy) <= ENERGY_TOLERANCE_UNITS


def test_telemetry_that_stops_ends_the_flight_without_a_wild_command(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    tiny_policy: Path,
) -> None:
    port = free_port()
    companion = companion_factory(port, tiny_policy)
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny",
                                  speedup=ROUTE_FAULT_SPEEDUP, seed=11)
    wait_until(lambda: len(companion.route_slots()) >= 1, timeout=30, what="a slot on the route")
    # Silence, while the companion flies its slots in OFFBOARD, for 30 s, from half a slot after its
    # first slot on the route (the mock's time, whenever the test gets here): MAVSDK calls the link
    # lost after 3 s, and the companion gives up after three slots without a state.
    at_s = (companion.route_slots()[0]["slot"] + 0.5) * load("tiny").uav.slot_s
    assert mock.control({"fault": "link_drop", "at": at_s, "duration_s": 30.0})["ok"]
    assert companion.wait(timeout=20) == 3
    assert companion.summary()["outcome"] == "telemetry_lost"
    stale = [r for r in companion.slots() if r["kind"] == "no_state"]
    assert len(stale) == 3 and all(r["faults"] == ["stale"] for r in stale)
    # The autopilot's own failsafe took the vehicle; the companion never put it back in OFFBOARD (its
    # one command after, HOLD, is sent into a dead link here and may or may not arrive).
    wait_until(lambda: bool(mock.events("offboard_lost")), timeout=10, what="the offboard failsafe")
    lost_t = mock.events("offboard_lost")[0]["t"]
    after = [e for e in mock.events("mode") if e["t"] > lost_t]
    assert all(e["to"] in ("POSCTL", "HOLD") for e in after), after
