"""Telemetry → (cell, location, energy), and what the sanity checks make of absurd telemetry."""

from __future__ import annotations

import math
from dataclasses import replace

import builders
import pytest

from companion.flight.state_mapping import StateMapper, TelemetryFault, energy_from_battery
from companion.vehicle.interface import Telemetry
from policies.world.route import battery_fraction_per_unit
from policies.world.scenario import load

TINY = load("tiny")  # square 10 m × 10 m, 2 cells of 4 locations of 5 m; E = 12, reserve 0.25


def telemetry(north: float, east: float, battery: float | None = 1.0, t: float = 0.0,
              resolution: float = 1e-4) -> Telemetry:
    return builders.telemetry(autopilot_time_s=t, north_m=north, east_m=east, battery_fraction=battery,
                              battery_resolution=resolution)


def units(e: int) -> float:
    """The battery fraction at which exactly e units remain."""
    return TINY.flight.battery_reserve + e * battery_fraction_per_unit(TINY)


@pytest.mark.parametrize(
    ("north", "east", "g"),
    [(2.5, 0.0, 0), (7.5, 0.0, 1), (10.0, 2.5, 2), (10.0, 7.5, 3), (7.5, 10.0, 4), (0.0, 2.5, 7)],
)
def test_position_maps_to_global_location_cell_and_location(north: float, east: float, g: int) -> None:
    reading = StateMapper(TINY).read(telemetry(north, east), wall_now_s=100.0)
    assert reading.faults == frozenset()
    assert reading.state is not None
    assert (reading.state.global_location, reading.state.cell, reading.state.location) == (g, g // 4, g % 4)


def test_battery_maps_to_energy_units_with_the_reserve_kept() -> None:
    mapper = StateMapper(TINY)
    for e in (12, 7, 1, 0):
        state = mapper.read(telemetry(2.5, 0.0, battery=units(e) + 1e-3), wall_now_s=100.0).state
        assert state is not None and state.energy == e
    # Below the reserve: still 0, never negative.
    state = mapper.read(telemetry(2.5, 0.0, battery=0.1), wall_now_s=100.0).state
    assert state is not None and state.energy == 0


def test_a_coarse_battery_reading_is_settled_by_the_prediction() -> None:
    paper = load("paper")  # one unit is 0.8/120 = 0.67 %: an integer percent cannot tell units apart
    unit = battery_fraction_per_unit(paper)
    true_fraction = 0.2 + 62.1 * unit  # 62 units left
    reading = round(true_fraction * 100) / 100  # 61 %
    assert energy_from_battery(paper, reading, 0.01, predicted=None) == 61
    assert energy_from_battery(paper, reading, 0.01, predicted=62) == 62
    # A prediction the reading rules out is overruled by the reading.
    assert energy_from_battery(paper, reading, 0.01, predicted=90) < 90


def test_a_battery_a_hair_below_a_unit_boundary_keeps_the_models_energy() -> None:
    paper = load("paper")
    unit = battery_fraction_per_unit(paper)
    fine = 1e-5  # a battery read in mAh: no ambiguity of its own
    just_below = 0.2 + 69.98 * unit  # the model says 70: true energy anywhere in [70, 71)
    assert energy_from_battery(paper, just_below, fine, predicted=None) == 69
    assert energy_from_battery(paper, just_below, fine, predicted=70) == 70
    # Two units away the model is wrong, and the battery is believed.
    assert energy_from_battery(paper, 0.2 + 67.5 * unit, fine, predicted=70) == 67
    assert energy_from_battery(paper, 0.2 + 72.5 * unit, fine, predicted=70) == 72


@pytest.mark.parametrize("field", ["north_m", "east_m", "autopilot_time_s"])
def test_not_finite_telemetry_gives_no_state(field: str) -> None:
    reading = StateMapper(TINY).read(replace(telemetry(2.5, 0.0), **{field: math.nan}), wall_now_s=100.0)
    assert reading.state is None
    assert reading.faults == {TelemetryFault.NOT_FINITE}


def test_stale_telemetry_gives_no_state() -> None:
    mapper = StateMapper(TINY, stale_after_s=1.0)
    assert mapper.read(telemetry(2.5, 0.0), wall_now_s=100.5).state is not None
    reading = mapper.read(telemetry(2.5, 0.0), wall_now_s=101.5)
    assert reading.state is None and reading.faults == {TelemetryFault.STALE}
    assert mapper.read(None, wall_now_s=0.0).faults == {TelemetryFault.STALE}


def test_unknown_battery_uses_the_predicted_energy_or_returns_to_charge() -> None:
    mapper = StateMapper(TINY)
    reading = mapper.read(telemetry(2.5, 0.0, battery=None), wall_now_s=100.0)
    assert TelemetryFault.BATTERY_UNKNOWN in reading.faults
    assert reading.state is not None and reading.state.energy == 0  # no prediction: go and charge
    mapper.expect_energy(9)
    for absurd in (None, math.nan, -0.5, 7.0):
        reading = mapper.read(telemetry(2.5, 0.0, battery=absurd), wall_now_s=100.0)
        assert TelemetryFault.BATTERY_UNKNOWN in reading.faults
        assert reading.state is not None and reading.state.energy == 9


def test_a_jump_is_ignored_until_it_persists() -> None:
    mapper = StateMapper(TINY)
    first = mapper.read(telemetry(2.5, 0.0, t=0.0), wall_now_s=100.0).state
    assert first is not None and first.global_location == 0
    # 0.1 s later, 30 m away: faster than three times the top speed.
    jumped = mapper.read(telemetry(10.0, 7.5, t=0.1), wall_now_s=100.0)
    assert TelemetryFault.JUMP in jumped.faults
    assert jumped.state is not None and jumped.state.global_location == 0
    second = mapper.read(telemetry(10.0, 7.5, t=0.2), wall_now_s=100.0)
    assert TelemetryFault.JUMP in second.faults
    believed = mapper.read(telemetry(10.0, 7.5, t=0.3), wall_now_s=100.0)
    assert TelemetryFault.JUMP not in believed.faults
    assert believed.state is not None and believed.state.global_location == 3
    # An ordinary move is no jump.
    moved = mapper.read(telemetry(10.0, 8.5, t=0.4), wall_now_s=100.0)
    assert TelemetryFault.JUMP not in moved.faults


def test_far_off_the_route_is_flagged() -> None:
    mapper = StateMapper(TINY)  # tiny: half a cell = 10 m, and 10 m is the cap
    near = mapper.read(telemetry(5.0, -3.0), wall_now_s=100.0)
    assert TelemetryFault.OFF_ROUTE not in near.faults
    far = StateMapper(TINY).read(telemetry(5.0, -25.0), wall_now_s=100.0)
    assert TelemetryFault.OFF_ROUTE in far.faults
    assert far.state is not None and far.state.cross_m == pytest.approx(25.0)


@pytest.mark.parametrize(("north", "g"), [(4.5, 1), (5.5, 1), (9.0, 1), (1.0, 0)])
def test_the_predicted_location_stands_within_three_quarters_of_a_step(north: float, g: int) -> None:
    # Location 1's centre is 7.5 m north (5 m steps): 3 m behind it (4.5, in location 0) the model's 1
    # stands, as after a sharp corner the guidance catches up; 6.5 m behind, the reading wins.
    mapper = StateMapper(TINY)
    mapper.expect_location(1)
    reading = mapper.read(telemetry(north, 0.0), wall_now_s=100.0)
    assert reading.state is not None and reading.state.global_location == g


def test_a_predicted_location_settles_only_the_next_reading() -> None:
    mapper = StateMapper(TINY)
    mapper.expect_location(1)
    mapper.read(telemetry(7.5, 0.0), wall_now_s=100.0)
    reading = mapper.read(telemetry(4.5, 0.0, t=0.1), wall_now_s=100.0)
    assert reading.state is not None and reading.state.global_location == 0


def test_a_predicted_location_is_spent_by_a_reading_without_a_state() -> None:
    mapper = StateMapper(TINY)
    mapper.expect_location(1)
    # Heard at wall 100 s, read at 200 s: stale, no state.
    assert mapper.read(telemetry(7.5, 0.0), wall_now_s=200.0, stale_after_s=1.0).state is None
    reading = mapper.read(telemetry(4.5, 0.0, t=0.1), wall_now_s=100.0)
    assert reading.state is not None and reading.state.global_location == 0


def test_the_plans_offsets_are_spent_by_a_reading_without_a_state() -> None:
    mapper = StateMapper(TINY)
    mapper.expect_offsets(3.0, 0.0)  # the plan puts the next reading 3 m ahead of the centre
    assert mapper.read(telemetry(8.0, 0.0), wall_now_s=200.0, stale_after_s=1.0).state is None  # stale
    reading = mapper.read(telemetry(5.5, 0.0, t=0.1), wall_now_s=100.0)
    assert reading.state is not None and reading.state.global_location == 1  # 5.5 m, not 5.5 − 3
