"""The flight world's corners: which level a vehicle flies from each location (policies.world.corners)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.flight.speed_policy import SpeedPolicy
from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import exact_figures, model_of
from policies.world import scenario as scenarios
from policies.world.corners import corner_speed, corners, flown_levels
from policies.world.flight import PLAN_ACCELERATION_FRACTION
from policies.world.scenario import Scenario


def paper() -> Scenario:
    return scenarios.load(scenarios.resolve("paper"))


def test_a_square_has_four_right_angle_corners_at_the_speed_the_radio_range_allows() -> None:
    sc = paper()
    cs = corners(sc)
    assert [round(c.along_m, 6) for c in cs] == [0.0, 60.0, 120.0, 180.0]
    a = PLAN_ACCELERATION_FRACTION * sc.vehicle.acceleration_mps2
    # r = v²/a and r·(1 − cos 45°) = radio range.
    expected = math.sqrt(a * sc.iot.radio_range_m / (1 - math.cos(math.pi / 4)))
    for c in cs:
        assert c.deflection_rad == pytest.approx(math.pi / 2)
        assert c.speed_mps == pytest.approx(expected)
    assert corner_speed(sc, 0.0) == math.inf


def test_the_fast_levels_are_flown_only_where_the_vehicle_can_brake_for_the_next_corner() -> None:
    sc = paper()
    flown = np.array(flown_levels(sc))
    speeds = np.array(sc.uav.speeds_mps)
    a = PLAN_ACCELERATION_FRACTION * sc.vehicle.acceleration_mps2
    v_c = corners(sc)[0].speed_mps
    step = sc.route.location_step_m
    side = 60.0
    for g in range(sc.G):
        start = (g + 0.5) * step % side  # every side is 60 m and the corners are at its ends
        for level in range(sc.A):
            end = start + sc.advance[flown[g, level]] * step
            v = speeds[flown[g, level]]
            # The level flown brakes to the corner's speed in time (or is the slowest level).
            if flown[g, level] != 0:
                room = side - end
                assert v * v <= v_c**2 + 2 * a * max(room, 0.0) + 1e-9  # braking for the next corner
                assert v * v <= v_c**2 + 2 * a * start + 1e-9  # speeding up out of the last one
                assert end <= side or v <= v_c
            assert speeds[flown[g, level]] <= speeds[level]
    # The slowest level is always flown as asked; 10 m/s mid-side; 15 m/s nowhere on 60 m sides
    # (braking from 15 to 6.4 m/s takes 23 m, speeding up again as much).
    assert (flown[:, 0] == 0).all()
    assert (flown[:, 1] == 1).any() and (flown[:, 1] == 0).any()
    assert (flown[:, 2] < 2).all()


def test_the_flight_world_flies_the_capped_level_and_the_paper_world_the_level_asked() -> None:
    sc = paper()
    flight, abstract = model_of(sc, "flight"), model_of(sc, "paper")
    assert (abstract.flown_level == np.arange(sc.A)[None, :]).all()
    fastest = fixed_speed(sc, sc.A - 1)
    # What fixed:2 earns is what the table of the levels really flown earns: one rule, one world.
    as_flown = flight.flown_level[np.arange(sc.G)[:, None], fastest]
    gain = exact_figures(sc, fastest, "flight").gain
    assert gain == pytest.approx(exact_figures(sc, as_flown, "flight").gain)
    capped = flight.flown_level[:, sc.A - 1] < sc.A - 1
    assert (flight.flown_advance[capped, sc.A - 1] < sc.advance[sc.A - 1]).all()
    assert (flight.flown_cost[capped, sc.A - 1] < sc.uav.energy_cost[sc.A - 1]).all()


def test_the_companion_flies_the_level_the_flight_world_allows() -> None:
    sc = paper()
    flown = flown_levels(sc)
    policy = SpeedPolicy.fixed(sc, sc.A - 1)
    for g in range(sc.G):
        assert policy.speed_level(g, sc.E) == flown[g][sc.A - 1]
    assert policy.actions.max() == sc.A - 1  # the table itself is kept as given
