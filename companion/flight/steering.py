"""Steering: the newest telemetry → the setpoint to fly now, for the course the slot loop has set.

The one way from telemetry to a setpoint: the slot loop sets a `Course` (at most once a slot, or on
a phase change of return-to-charge); `SetpointStream` asks `setpoint(telemetry)` at its steady rate
and sends what comes back. Nothing here waits, commands the vehicle or decides a speed level.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from companion.flight.guidance import Guidance, SlotPlan
from companion.flight.safety import stale_steer_after_s
from companion.flight.state_mapping import JumpGuard
from companion.vehicle.clock import AutopilotClock
from companion.vehicle.interface import Setpoint, Telemetry
from policies.world.flight import Transit
from policies.world.scenario import Scenario


@dataclass(frozen=True)
class Hover:
    """Stop where the vehicle is, at the route's altitude (no trustworthy state: nothing to fly to)."""


@dataclass(frozen=True)
class ToPoint:
    """Fly straight to a point and stop on it, at the route's altitude or `altitude_m`."""

    north_m: float
    east_m: float
    altitude_m: float | None = None


@dataclass(frozen=True)
class AlongRoute:
    """Fly one slot's plan along the route."""

    plan: SlotPlan
    along_m: float
    """Where the UAV was along the route when the plan was made (the first projection's hint)."""


@dataclass(frozen=True)
class AlongTransit:
    """Fly a planned leg to or from the station (`policies.world.flight.Transit`, the flight world's
    plan), started at autopilot time `start_s`, and hold its end point once it is flown."""

    transit: Transit
    start_s: float


Course = Hover | ToPoint | AlongRoute | AlongTransit


class Steering:
    def __init__(self, scenario: Scenario, clock: AutopilotClock) -> None:
        self.guidance = Guidance(scenario)
        self.route = self.guidance.route
        self.jump_guard = JumpGuard(scenario)
        self.clock = clock
        self.course: Course | None = None
        """None: nothing to stream (landed, charging, handed back)."""
        self._along_hint: float | None = None

    def steer(self, course: Course | None) -> None:
        """Fly `course` from now on (None: stop streaming)."""
        if isinstance(course, AlongRoute):
            self._along_hint = course.along_m
        self.course = course

    def to_location_centre(self, global_location: int) -> ToPoint:
        north, east = self.route.location_centre(global_location)
        return ToPoint(north, east)

    def setpoint(self, t: Telemetry) -> Setpoint | None:
        """The setpoint for `t` under the current course; None when there is nothing to stream."""
        course = self.course
        if course is None:
            return None
        if time.monotonic() - t.received_wall_s > stale_steer_after_s(self.clock.speedup):
            # Nothing heard for a second of the autopilot's time (a lost link): an old position never
            # steers, nor an old altitude; stop where the vehicle is until the flight gives up.
            return self.guidance.hover(math.nan)
        if isinstance(course, Hover):
            return self.guidance.hover(t.down_m)
        if not self.jump_guard.plausible(t):
            # A position that teleports never steers: hover until the slot loop hands over to HOLD.
            return self.guidance.hover(t.down_m)
        if isinstance(course, ToPoint):
            return self.guidance.to_point(course.north_m, course.east_m, t.north_m, t.east_m, t.down_m,
                                          altitude_m=course.altitude_m)
        if isinstance(course, AlongTransit):
            return self.guidance.along_transit(course.transit, self.clock.now() - course.start_s,
                                               t.north_m, t.east_m, t.down_m)
        along = self.route.project(t.north_m, t.east_m, near_along_m=self._along_hint).along_m
        self._along_hint = along
        return self.guidance.along_route(course.plan, self.clock.now(), t.north_m, t.east_m, t.down_m, along)
