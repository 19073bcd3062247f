"""The companion flying the mock autopilot through real sockets, checked against the mock's ground truth."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from companion_process import CompanionProcess, wait_until
from mock_autopilot import MockAutopilot
from mqtt_broker import MosquittoBroker
from mqtt_listener import MqttListener

from companion.flight.state_mapping import ENERGY_TOLERANCE_UNITS
from companion.ports import free_port
from policies.artifacts.artifact import read_artifact
from policies.world.model import Model
from policies.world.route import RouteGeometry, global_location
from policies.world.scenario import load

pytestmark = pytest.mark.e2e

SPEEDUP = 5.0


def by_slot(records: list[dict[str, Any]], slot_s: float) -> dict[int, dict[str, Any]]:
    """The mock's slot records by slot number; each holds the state at exactly k · slot_s."""
    for record in records:
        assert record["t"] == pytest.approx(record["slot"] * slot_s, abs=1e-3)
    return {record["slot"]: record for record in records}


def predicted_energy(before: dict[str, Any] | None, record: dict[str, Any], world: Model) -> int | None:
    """The model's prediction of a slot's e, from the slot before (as the companion's mission makes
    it): the last route slot's e less its level's cost; on resuming, the flight world's
    `return_energy`; none after a slot without a state (the first, one slept through)."""
    if before is None:
        return None
    if before["kind"] == "route":
        return max(before["energy"] - world.scenario.uav.energy_cost[before["speed_level"]], 0)
    if before["kind"] == "away":
        return int(world.return_energy[record["global_location"]])
    return None


def energy_agrees(energy: int, predicted: int | None, true_units: int) -> bool:
    """The companion's e against the mock's true unit: the same, or the model's prediction standing
    over a battery that reads within `ENERGY_TOLERANCE_UNITS` of it. The model's e stands for a true
    energy in [e, e + 1), so a battery a hair under a unit boundary reads one less under a model that
    is right (companion.flight.state_mapping.energy_from_battery)."""
    if energy == true_units:
        return True
    return energy == predicted and abs(energy - true_units) <= ENERGY_TOLERANCE_UNITS


def test_two_battery_cycles_resume_where_they_left_and_see_what_the_mock_flew(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    mosquitto: MosquittoBroker, tiny_policy: Path,
) -> None:
    port = free_port()
    ground = MqttListener(mosquitto.url, "fastorslow/uav/cycles/#")
    companion = companion_factory(port, tiny_policy, mqtt=mosquitto.url,
                                  extra=["--charges", "2", "--uav-id", "cycles"])
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny", speedup=SPEEDUP,
                                  seed=3, mqtt=mosquitto.url)
    assert companion.wait(timeout=50) == 0, companion.stderr()[-3000:]
    at_end = mock.status()  # the companion ends on the route, where it came back to after charge 2
    summary = companion.summary()
    assert summary["outcome"] == "done"
    assert summary["charges"] == 2
    assert len(mock.events("battery_swapped")) == 2

    seen = companion.slots()
    truth = by_slot(mock.truth("slot"), load("tiny").uav.slot_s)
    route = [r for r in seen if r["kind"] == "route"]
    # Tiny's flight world affords a few route slots per battery (the rest is the trip to the station
    # and back, docs/flight-world.md): 3 and 2 in `companion demo --scenario tiny --speedup 5`.
    assert len(route) >= 4
    # Every slot the companion decided in: the mock flew it at the same place and energy.
    tiny = load("tiny")
    world = Model(tiny, "flight")
    for i, record in enumerate(seen):
        if record["kind"] not in ("route", "depleted"):
            continue
        flown = truth[record["slot"]]
        assert (record["global_location"], record["cell"], record["location"]) == (
            flown["g"], flown["cell"], flown["location"]), (record, flown)
        predicted = predicted_energy(seen[i - 1] if i else None, record, world)
        assert energy_agrees(record["energy"], predicted, flown["energy_units"]), (record, predicted, flown)
        assert flown["mode"] == "OFFBOARD" and flown["over_route"]

    # Each charge: left at g when the policy's level there was not affordable in the flight world
    # (docs/flight-world.md), with the energy the mock's battery held (by `energy_agrees`, above);
    # came back to g, full again.
    depleted = [i for i, r in enumerate(seen) if r["kind"] == "depleted"]
    assert len(depleted) == 2
    actions = read_artifact(tiny_policy).actions
    for i in depleted:
        left = seen[i]
        g, e = left["global_location"], left["energy"]
        assert e >= world.reserve[g] and not world.flies[g, e, actions[g, e]]
        if i == depleted[-1]:
            # The flight ended on coming back: over the centre of the location it left, at altitude.
            centre = RouteGeometry.of(tiny).location_centre(left["global_location"])
            assert math.dist(centre, (at_end["north"], at_end["east"])) < 1.5
            assert abs(-at_end["down"] - tiny.flight.altitude_m) < 1.5
            assert at_end["mode"] == "HOLD"
            assert all(r["kind"] == "away" for r in seen[i + 1:])
            continue
        back = next(r for r in seen[i + 1:] if r["kind"] != "away")
        assert back["kind"] == "route"
        assert back["global_location"] == left["global_location"]
        assert truth[back["slot"]]["g"] == left["global_location"]
        assert truth[back["slot"]]["over_route"]
        assert all(r["kind"] == "away" for r in seen[i + 1:seen.index(back)])
        # Between leaving and coming back the mock swapped the battery at the station.
        swaps = [e for e in mock.events("battery_swapped") if left["slot"] <= e["t"] <= back["slot"]]
        assert len(swaps) == 1
    # The slots are consecutive: nothing skipped, nothing counted twice.
    slots = [r["slot"] for r in seen]
    assert slots == list(range(slots[0], slots[0] + len(slots)))

    # What a ground station heard: one report per slot with the decision, every phase of both charges.
    time.sleep(0.5)
    ground.stop()
    reports = ground.on("slot")
    assert [r["slot"] for r in reports] == slots
    assert [(r["slot"], r["speed_level"]) for r in reports if r["kind"] == "route"] == [
        (r["slot"], r["speed_level"]) for r in route]
    phases = [e["phase"] for e in ground.on("event") if e["kind"] == "return_to_charge"]
    one = ["to_station", "landing", "charging", "taking_off", "to_route", "resumed"]
    assert phases == one + one
    modes = [(e["from"], e["to"]) for e in ground.on("event") if e["kind"] == "mode"]
    assert modes.count(("offboard", "land")) == 2  # one landing per charge
    # The companion's OFFBOARD after the first takeoff and after each swap (tiny's TAKEOFF to its 1 m
    # handover is too short for a heartbeat to always show it: the mode seen before is TAKEOFF or HOLD;
    # PX4's own return to OFFBOARD after the disarm on the station comes from LAND).
    assert sum(1 for before, to in modes if to == "offboard" and before in ("takeoff", "hold")) == 3
    assert [s["state"] for s in ground.on("status")][-1] == "offline"

def test_taking_over_a_vehicle_already_flying(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    tiny_policy: Path,
) -> None:
    first_port, second_port = free_port(), free_port()
    first = companion_factory(first_port, tiny_policy, extra=["--slots", "2"])
    links = [f"udpout://127.0.0.1:{first_port}", f"udpout://127.0.0.1:{second_port}"]
    # Real time: hovering drains tiny's 12 units at one a world second, and a companion's start
    # (MAVSDK, health, home) takes wall seconds on a loaded machine; at speedup 5 the second one
    # found the battery drained below what 3 route slots and the reserve need before it got going.
    mock = mock_autopilot_factory(connect=links, scenario="tiny", speedup=1.0, seed=7)
    assert first.wait(timeout=30) == 0
    assert mock.status()["mode"] == "HOLD"  # left flying, in the autopilot's hands
    arms = len(mock.events("armed"))
    # Without --take-over a companion refuses a vehicle that is already flying ...
    refused = companion_factory(second_port, tiny_policy)
    assert refused.wait(timeout=30) == 3
    assert "already flying; pass --take-over" in refused.summary()["outcome"]
    assert "already flying; pass --take-over" in refused.stderr()
    # ... with it, it flies on from where the vehicle is, without taking off. Hovering drains tiny's
    # small battery by a unit a slot, and a loaded machine may take seconds to start a companion: keep
    # the battery full until the companion has taken the vehicle (its switch to OFFBOARD), so that it
    # flies the route. Refilled only until "New system on", it began its first slot 3 to 5 units down,
    # at 7, the least that flies two route slots (the third leaves the route). A rise before its first
    # slot is no jump to it (the plausibility check compares a reading with the last slot's energy),
    # and one refill after it is a fraction of a unit, within PLAUSIBLE_SLACK_UNITS.
    here = mock.status()
    # Two slots: what tiny's 12 units afford on the route beside the flight world's reserve to get home.
    second = companion_factory(second_port, tiny_policy, extra=["--take-over", "--slots", "2"])

    def refilled_until_taken() -> bool:
        assert mock.control({"fault": "battery_jump", "to": 1.0})["ok"]
        return sum(e["to"] == "OFFBOARD" for e in mock.events("mode")) >= 2

    wait_until(refilled_until_taken, timeout=30, what="the companion switching the vehicle to OFFBOARD")
    assert second.wait(timeout=30) == 0, second.stderr()[-2000:]
    assert len(second.route_slots()) == 2, [(r["slot"], r["kind"], r["energy"]) for r in second.slots()]
    tiny = load("tiny")
    nearest = global_location(tiny, RouteGeometry.of(tiny).project(here["north"], here["east"]).along_m)
    # It flies on from there: the first slot starts where it hovered, or (the switch to OFFBOARD and
    # the first slot boundary are a fraction of a slot apart, as the wall clock falls) within the one
    # slot's advance it may already have flown toward the route's next location.
    ahead = (second.route_slots()[0]["global_location"] - nearest) % tiny.G
    assert ahead <= max(tiny.advance), (second.route_slots()[0]["global_location"], nearest)
    assert len(mock.events("armed")) == arms
    assert [e["event"] for e in mock.events() if e["event"] == "takeoff_detected"] == ["takeoff_detected"]
    offboard = [e for e in mock.events("mode") if e["to"] == "OFFBOARD"]
    assert len(offboard) == 2
