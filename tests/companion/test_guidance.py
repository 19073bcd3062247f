"""Speed level → setpoint: along the tangent, pulled back onto the route, and always within limits."""

from __future__ import annotations

import itertools
import math

import pytest

from companion.flight.guidance import (
    Guidance,
    Limits,
    Setpoint,
    SlotPlan,
    boundary_energy_units,
    clamp,
    speed_change_window_s,
)
from policies.world.scenario import load

PAPER = load("paper")  # square of 60 m sides, flown north first; speeds 5, 10, 15; altitude 20 m


def test_on_the_route_on_time_the_setpoint_is_the_level_speed_along_the_tangent() -> None:
    guidance = Guidance(PAPER)
    plan = SlotPlan(start_s=10.0, start_along_m=12.5, speed_mps=10.0, duration_s=1.0)
    sp = guidance.along_route(plan, now_s=10.5, north_m=17.5, east_m=0.0, down_m=-20.0, along_m=17.5)
    assert (sp.north_mps, sp.east_mps, sp.down_mps) == pytest.approx((10.0, 0.0, 0.0))
    assert sp.yaw_deg == pytest.approx(0.0)
    # Second leg: flying east.
    sp = guidance.along_route(SlotPlan(0.0, 70.0, 5.0, 1.0), 0.0, 60.0, 10.0, -20.0, 70.0)
    assert (sp.north_mps, sp.east_mps) == pytest.approx((0.0, 5.0))
    assert sp.yaw_deg == pytest.approx(90.0)


def test_cross_track_error_pulls_back_onto_the_route_and_altitude_is_held() -> None:
    guidance = Guidance(PAPER)
    plan = SlotPlan(0.0, 30.0, 5.0, 1.0)
    sp = guidance.along_route(plan, 0.0, north_m=30.0, east_m=-2.0, down_m=-18.0, along_m=30.0)
    assert sp.east_mps > 0  # back toward east = 0, at the level's speed
    assert math.hypot(sp.north_mps, sp.east_mps) == pytest.approx(5.0)
    assert sp.down_mps < 0  # climb back to 20 m


def test_the_next_slots_speed_is_taken_ahead_of_the_boundary() -> None:
    guidance = Guidance(PAPER)
    plan = SlotPlan(0.0, 12.5, 5.0, 1.0, next_speed_mps=15.0)
    early = guidance.along_route(plan, 0.5, 15.0, 0.0, -20.0, along_m=15.0)
    late = guidance.along_route(plan, 0.8, 16.5, 0.0, -20.0, along_m=16.5)
    assert early.north_mps == pytest.approx(5.0)
    assert late.north_mps == pytest.approx(15.0)  # 0.3 s ahead is the next slot


def test_corners_are_turned_ahead_of_time() -> None:
    guidance = Guidance(PAPER)
    plan = SlotPlan(0.0, 57.5, 10.0, 1.0, next_speed_mps=10.0)
    # 1 m before the first corner at 10 m/s: 0.3 s ahead is already the second leg (east).
    sp = guidance.along_route(plan, 0.15, 59.0, 0.0, -20.0, along_m=59.0)
    assert sp.east_mps > 5.0 and abs(sp.north_mps) < 5.0


def test_a_lagging_uav_speeds_up_and_one_ahead_never_flies_backwards() -> None:
    guidance = Guidance(PAPER)
    plan = SlotPlan(0.0, 30.0, 5.0, 1.0)
    behind = guidance.along_route(plan, 0.5, 30.0, 0.0, -20.0, along_m=30.0)  # reference at 32.5
    assert behind.north_mps > 5.0
    ahead = guidance.along_route(plan, 0.0, 45.0, 0.0, -20.0, along_m=45.0)
    assert ahead.north_mps >= 0.0


def test_the_route_wraps_at_the_last_corner() -> None:
    guidance = Guidance(PAPER)
    plan = SlotPlan(0.0, 238.0, 5.0, 1.0, next_speed_mps=5.0)  # 2 m before the end of the closed route
    sp = guidance.along_route(plan, 1.0, north_m=0.0, east_m=1.0, down_m=-20.0, along_m=239.0)
    # The reference (243 m = 3 m into the next round) is 4 m ahead, not 236 m behind: 5 m/s plus
    # 1/s × 4 m, toward the carrot 5 m ahead, past the corner on the first leg (flown north).
    assert math.hypot(sp.north_mps, sp.east_mps) == pytest.approx(9.0)
    assert sp.north_mps > 0


@pytest.mark.parametrize(
    "setpoint",
    [Setpoint(100.0, 0.0, 0.0, 0.0), Setpoint(30.0, -40.0, 20.0, 10.0), Setpoint(0.0, 0.0, -50.0, 0.0)],
)
def test_every_setpoint_is_clamped_to_the_scenario_limits(setpoint: Setpoint) -> None:
    limits = Limits.of(PAPER)
    assert limits.max_speed_mps == 15.0
    assert limits.max_climb_mps == PAPER.vehicle.climb_mps
    assert limits.max_descent_mps == PAPER.vehicle.descent_mps
    out = clamp(setpoint, limits)
    assert math.hypot(out.north_mps, out.east_mps) <= 15.0 + 1e-9
    assert -limits.max_climb_mps - 1e-9 <= out.down_mps <= limits.max_descent_mps + 1e-9
    # Direction is kept.
    if math.hypot(setpoint.north_mps, setpoint.east_mps) > 0:
        assert math.atan2(out.east_mps, out.north_mps) == pytest.approx(
            math.atan2(setpoint.east_mps, setpoint.north_mps))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_setpoint_that_is_not_finite_becomes_a_hover(bad: float) -> None:
    out = clamp(Setpoint(bad, 3.0, 1.0, bad), Limits.of(PAPER))
    assert (out.north_mps, out.east_mps, out.down_mps, out.yaw_deg) == (0.0, 0.0, 0.0, 0.0)


def test_far_away_guidance_never_exceeds_the_limits() -> None:
    guidance = Guidance(PAPER)
    plan = SlotPlan(0.0, 0.0, 15.0, 1.0)
    for north, east, down in [(500.0, -300.0, -200.0), (-1e6, 1e6, 0.0), (30.0, 30.0, -20.0)]:
        along = guidance.route.project(north, east).along_m
        sp = guidance.along_route(plan, 0.5, north, east, down, along)
        assert math.hypot(sp.north_mps, sp.east_mps) <= 15.0 + 1e-9
        assert -PAPER.vehicle.climb_mps <= sp.down_mps <= PAPER.vehicle.descent_mps
        sp = guidance.to_point(0.0, 0.0, north, east, down)
        assert math.hypot(sp.north_mps, sp.east_mps) <= 15.0 + 1e-9


def test_flying_to_a_point_slows_down_near_it_in_time_to_stop() -> None:
    guidance = Guidance(PAPER)
    far = guidance.to_point(30.0, 30.0, -100.0, -100.0, -20.0)
    near = guidance.to_point(30.0, 30.0, 29.0, 30.0, -20.0)
    there = guidance.to_point(30.0, 30.0, 30.0, 30.0, -20.0)
    assert math.hypot(far.north_mps, far.east_mps) == pytest.approx(15.0)
    assert 0 < near.north_mps < 15.0 and near.east_mps == pytest.approx(0.0)
    assert (there.north_mps, there.east_mps) == (0.0, 0.0)
    # Never faster than a 2.5 m/s² stop allows: no overshoot from a vehicle that lags its setpoint.
    for distance in (1.0, 5.0, 10.0, 20.0, 40.0):
        sp = guidance.to_point(30.0 + distance, 30.0, 30.0, 30.0, -20.0)
        assert sp.north_mps <= math.sqrt(2 * 2.5 * distance) + 1e-9


def test_a_change_of_speed_is_a_ramp_centred_on_its_boundary_that_ends_where_the_model_does() -> None:
    # 15 m/s, then 5 m/s from the boundary at t = 1 s: a window of 2.5 s (10 m/s at 4 m/s²).
    window = speed_change_window_s(PAPER)
    assert window == pytest.approx((15.0 - 5.0) / (0.8 * PAPER.vehicle.acceleration_mps2))
    plan = SlotPlan(0.0, 100.0, 15.0, 1.0, next_speed_mps=5.0, later_mps=(5.0, 5.0),
                    earlier_mps=(15.0, 15.0), window_s=window)
    times = [i * 0.01 for i in range(-100, 400)]
    refs = [plan.reference(t)[1] if t >= 0 else plan.smoothed(t)[1] for t in times]
    # Never faster than the planned acceleration, and steady outside the window around the boundary.
    accel = [abs(b - a) / 0.01 for a, b in itertools.pairwise(refs)]
    assert max(accel) <= 0.8 * PAPER.vehicle.acceleration_mps2 + 1e-6
    assert plan.smoothed(1.0 - window / 2 - 0.01)[1] == pytest.approx(15.0)  # before the slot began
    assert plan.reference(1.0 + window / 2 + 0.01)[1] == pytest.approx(5.0)
    # Slowing down, the reference is behind the model's location centre at the boundary by Δv·w/8 …
    assert plan.boundary_offset_m == pytest.approx(-(15.0 - 5.0) * window / 8)
    # … and back on the model's steps once the ramp is over: 15 m in the slot, 5 m/s after.
    along, _ = plan.reference(1.0 + window / 2 + 0.5)
    assert along == pytest.approx(100.0 + 15.0 + 5.0 * (window / 2 + 0.5))
    # The ramp spends energy before the boundary that it saves after: counted against the model.
    assert boundary_energy_units(plan, PAPER) < 0  # slowing early: less used by the boundary


def test_steady_speed_plans_are_the_model_steps() -> None:
    plan = SlotPlan(0.0, 10.0, 10.0, 1.0, next_speed_mps=10.0, later_mps=(10.0,), earlier_mps=(10.0,),
                    window_s=speed_change_window_s(PAPER))
    assert plan.reference(0.5) == pytest.approx((15.0, 10.0))
    assert plan.boundary_offset_m == pytest.approx(0.0)
    assert boundary_energy_units(plan, PAPER) == pytest.approx(0.0, abs=1e-9)


def test_a_planned_transit_is_flown_at_its_velocity_ahead_and_pulled_to_its_position() -> None:
    from policies.world.flight import plan_transit

    guidance = Guidance(PAPER)
    transit = plan_transit(PAPER, (30.0, 30.0, 2.0), (0.0, 0.0), (0.0, 7.5, PAPER.flight.altitude_m))
    t = transit.duration_s / 2
    (n, e, h), _ = transit.at(t)
    _, (vn, ve, vu) = transit.at(t + 0.5)
    on_plan = guidance.along_transit(transit, t, n, e, -h)
    assert (on_plan.north_mps, on_plan.east_mps, on_plan.down_mps) == pytest.approx((vn, ve, -vu))
    # 2 m east of the plan and 1 m high: pulled back west and down, on top of the plan's velocity
    # (1 m low would ask for more than the climb limit the plan already flies at).
    off_plan = guidance.along_transit(transit, t, n, e + 2.0, -h - 1.0)
    assert off_plan.east_mps == pytest.approx(ve - 2.0)
    assert off_plan.down_mps == pytest.approx(-vu + 1.0)
    # Past its end the plan's end point is held.
    end = guidance.along_transit(transit, transit.duration_s + 5.0, 0.0, 7.5, -PAPER.flight.altitude_m)
    assert (end.north_mps, end.east_mps, end.down_mps) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_a_planned_transit_far_from_the_vehicle_is_clamped_to_the_limits() -> None:
    from policies.world.flight import plan_transit

    guidance, limits = Guidance(PAPER), Limits.of(PAPER)
    transit = plan_transit(PAPER, (30.0, 30.0, 2.0), (0.0, 0.0), (0.0, 7.5, PAPER.flight.altitude_m))
    sp = guidance.along_transit(transit, 1.0, 500.0, -400.0, 100.0)
    assert math.hypot(sp.north_mps, sp.east_mps) <= limits.max_speed_mps + 1e-9
    assert -limits.max_climb_mps - 1e-9 <= sp.down_mps <= limits.max_descent_mps + 1e-9
