"""Steering (a course → the setpoint for each snapshot) and the one carry-forward of a snapshot."""

from __future__ import annotations

import math
import time
from typing import Any

import pytest
from builders import telemetry

from companion.flight.guidance import SlotPlan
from companion.flight.state_mapping import JUMPS_BELIEVED_AFTER, battery_at, carried_to
from companion.flight.steering import AlongRoute, AlongTransit, Hover, Steering, ToPoint
from companion.vehicle.clock import AutopilotClock
from companion.vehicle.interface import Telemetry
from policies.world.flight import plan_transit
from policies.world.route import RouteGeometry
from policies.world.scenario import load

TINY = load("tiny")  # square 10 m × 10 m, locations of 5 m


def test_the_battery_is_carried_from_its_own_reading_at_the_reported_current() -> None:
    t = telemetry(autopilot_time_s=10.0, battery_fraction=0.8, battery_time_s=9.5, battery_drain_per_s=0.01)
    assert battery_at(t, 10.0) == pytest.approx(0.795)
    assert battery_at(t, 10.4) == pytest.approx(0.791)
    # A reading more than a second away is not carried (it would be a guess, not a measure).
    assert battery_at(t, 10.6) == 0.8
    # Without a time of its own, the reading stands for the snapshot's time.
    assert battery_at(telemetry(autopilot_time_s=10.0, battery_fraction=0.8, battery_drain_per_s=0.01),
                      10.5) == pytest.approx(0.795)
    assert battery_at(telemetry(battery_fraction=None, battery_drain_per_s=0.01), 0.5) is None


def test_a_snapshot_is_carried_to_the_slot_start_at_its_velocity() -> None:
    t = telemetry(autopilot_time_s=10.0, north_m=1.0, velocity_north_mps=2.0, velocity_down_mps=-1.0,
                  battery_fraction=0.8, battery_drain_per_s=0.01)
    at = carried_to(t, 10.25)
    assert at is not None
    assert (at.autopilot_time_s, at.north_m, at.down_m) == pytest.approx((10.25, 1.5, -10.25))
    assert at.battery_fraction == pytest.approx(0.7975)
    assert battery_at(at, at.autopilot_time_s) == pytest.approx(0.7975)  # carried once, not twice
    assert carried_to(t, 12.0) is t  # too far to carry
    assert carried_to(None, 1.0) is None


def fresh(**fields: Any) -> Telemetry:
    """A snapshot heard just now (one heard more than a second of autopilot time ago never steers)."""
    return telemetry(received_wall_s=time.monotonic(), **fields)


def test_each_course_gives_its_setpoint_and_no_course_gives_none() -> None:
    clock = AutopilotClock(speedup=1.0)
    clock.observe(0.0, time.monotonic())
    steering = Steering(TINY, clock)
    here = fresh(north_m=2.5, east_m=0.0, down_m=-8.0)
    assert steering.setpoint(here) is None
    steering.steer(Hover())
    hover = steering.setpoint(here)
    assert hover is not None and (hover.north_mps, hover.east_mps) == (0.0, 0.0) and hover.down_mps < 0
    steering.steer(ToPoint(7.5, 0.0))
    to_point = steering.setpoint(here)
    assert to_point is not None and to_point.north_mps > 0 and to_point.east_mps == pytest.approx(0.0)
    plan = SlotPlan(start_s=0.0, start_along_m=2.5, speed_mps=TINY.uav.speeds_mps[0], duration_s=1.0)
    steering.steer(AlongRoute(plan, along_m=2.5))
    along = steering.setpoint(here)
    assert along is not None and along.north_mps > 0  # the route's first leg runs north
    # A planned leg, started now, from where the vehicle is to (7.5, 0) at the route's altitude.
    transit = plan_transit(TINY, (2.5, 0.0, 8.0), (0.0, 0.0), (7.5, 0.0, TINY.flight.altitude_m))
    steering.steer(AlongTransit(transit, start_s=clock.now()))
    leg = steering.setpoint(here)
    assert leg is not None and leg.north_mps > 0 and leg.down_mps < 0 and leg.east_mps == pytest.approx(0.0)
    steering.steer(None)
    assert steering.setpoint(here) is None


def test_a_position_that_teleports_never_steers() -> None:
    clock = AutopilotClock(speedup=1.0)
    clock.observe(0.0, time.monotonic())
    steering = Steering(TINY, clock)
    steering.steer(ToPoint(7.5, 0.0))
    assert steering.setpoint(fresh(autopilot_time_s=0.0, north_m=2.5)) is not None
    # One outlier: hovered through, not yet believed.
    jumped = steering.setpoint(fresh(autopilot_time_s=0.1, north_m=500.0))
    assert jumped is not None and (jumped.north_mps, jumped.east_mps) == (0.0, 0.0)
    assert not steering.jump_guard.jumped
    back = steering.setpoint(fresh(autopilot_time_s=0.14, north_m=2.6))
    assert back is not None and back.north_mps > 0
    # A sample older than the last one judged (delivered late) is no jump.
    assert steering.setpoint(fresh(autopilot_time_s=0.05, north_m=2.55)) is not None
    assert not steering.jump_guard.jumped
    # A position that stays away is a jump: never steered on, and the flight is told.
    for i in range(JUMPS_BELIEVED_AFTER):
        jumped = steering.setpoint(fresh(autopilot_time_s=0.2 + 0.04 * i, north_m=500.0))
        assert jumped is not None and (jumped.north_mps, jumped.east_mps) == (0.0, 0.0)
    assert steering.jump_guard.jumped


def test_a_snapshot_heard_too_long_ago_never_steers() -> None:
    """A lost link: the newest position and altitude are old; whatever the course, the setpoint stops
    the vehicle where it is (no climb or descent toward an altitude it may no longer have)."""
    clock = AutopilotClock(speedup=5.0)
    clock.observe(0.0, time.monotonic())
    steering = Steering(TINY, clock)
    # Flying to the station, low: fresh, it descends and flies on; 0.5 s of wall time (2.5 autopilot
    # seconds at speedup 5: the wall clock's floor) later it no longer steers.
    for course in (ToPoint(7.5, 0.0, altitude_m=1.0), Hover()):
        steering.steer(course)
        heard = time.monotonic()
        flying = steering.setpoint(telemetry(north_m=2.5, down_m=-8.0, received_wall_s=heard))
        assert flying is not None and (flying.north_mps, flying.down_mps) != (0.0, 0.0)
        old = steering.setpoint(telemetry(north_m=2.5, down_m=-8.0, received_wall_s=heard - 0.6))
        assert old is not None and (old.north_mps, old.east_mps, old.down_mps) == (0.0, 0.0, 0.0)


def test_the_route_answers_the_centre_of_a_location() -> None:
    route = RouteGeometry.of(TINY)
    assert route.location_centre_along_m(0) == 2.5
    assert route.location_centre(1) == pytest.approx((7.5, 0.0))
    assert route.location_centre(2) == pytest.approx((10.0, 2.5))
    assert math.isnan(RouteGeometry(((0.0, 0.0), (1.0, 0.0))).location_step_m)
