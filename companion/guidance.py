"""Speed level → velocity setpoint along the route, and flying to a point; every setpoint clamped.

Along the route the UAV follows a reference point that starts a slot at the centre of its location
and moves at `v_a` for the slot, so each slot ends at the centre of location `g + k_a`, as the model
says, even though the vehicle lags its setpoints. The setpoint is the route tangent times `v_a`, plus a
pull toward the reference along the track and toward the route across it, altitude held. Flying at
location centres keeps the reading of `g` at slot boundaries away from location edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from policies.air import RouteGeometry
from policies.scenario import Scenario

ALONG_GAIN = 1.0
"""1/s: how hard the UAV is pulled toward the slot's reference point along the track."""
CROSS_GAIN = 1.0
"""1/s: how hard it is pulled back onto the route."""
ALTITUDE_GAIN = 1.0
MAX_VERTICAL_MPS = 3.0
"""Climb and descent limit (PX4's MPC_Z_VEL_MAX_UP default)."""
BRAKING_MPS2 = 2.5
"""Flying to a point, plan to stop at this deceleration: half PX4's default MPC_ACC_HOR (5 m/s²), so
that a vehicle lagging its setpoint still stops on the point instead of overshooting it."""
ARRIVE_GAIN = 1.0
"""1/s: within the last metres, the speed toward the point is this times the distance left."""


@dataclass(frozen=True)
class Setpoint:
    north_mps: float
    east_mps: float
    down_mps: float
    yaw_deg: float


@dataclass(frozen=True)
class Limits:
    max_speed_mps: float
    """Horizontal: the scenario's highest `speeds_mps`."""
    max_vertical_mps: float
    altitude_m: float

    @classmethod
    def of(cls, scenario: Scenario) -> Limits:
        return cls(max(scenario.uav.speeds_mps), MAX_VERTICAL_MPS, scenario.flight.altitude_m)


@dataclass(frozen=True)
class SlotPlan:
    """What one slot flies: from `start_along_m` at `speed_mps`, starting at autopilot time `start_s`."""

    start_s: float
    start_along_m: float
    speed_mps: float
    duration_s: float


def clamp(setpoint: Setpoint, limits: Limits) -> Setpoint:
    """The setpoint within the limits; anything not finite becomes a hover."""
    values = (setpoint.north_mps, setpoint.east_mps, setpoint.down_mps)
    if not all(math.isfinite(v) for v in values):
        return Setpoint(0.0, 0.0, 0.0, setpoint.yaw_deg if math.isfinite(setpoint.yaw_deg) else 0.0)
    n, e, d = values
    horizontal = math.hypot(n, e)
    if horizontal > limits.max_speed_mps:
        n, e = n * limits.max_speed_mps / horizontal, e * limits.max_speed_mps / horizontal
    d = min(max(d, -limits.max_vertical_mps), limits.max_vertical_mps)
    yaw = setpoint.yaw_deg if math.isfinite(setpoint.yaw_deg) else 0.0
    return Setpoint(n, e, d, yaw)


def _yaw(north: float, east: float) -> float:
    return math.degrees(math.atan2(east, north)) if math.hypot(north, east) > 1e-6 else 0.0


def _altitude_hold(down_m: float, limits: Limits) -> float:
    return ALTITUDE_GAIN * (-limits.altitude_m - down_m)


class Guidance:
    def __init__(self, scenario: Scenario) -> None:
        self.route = RouteGeometry.of(scenario)
        self.limits = Limits.of(scenario)

    def along_route(self, plan: SlotPlan, now_s: float, north_m: float, east_m: float, down_m: float,
                    along_m: float) -> Setpoint:
        """The setpoint that flies `plan` from the UAV's position (projected at `along_m`)."""
        elapsed = min(max(now_s - plan.start_s, 0.0), plan.duration_s)
        reference = plan.start_along_m + plan.speed_mps * elapsed
        length = self.route.length_m
        # Signed along-track gap, the route being closed.
        gap = (reference - along_m + length / 2) % length - length / 2
        speed = plan.speed_mps + ALONG_GAIN * gap
        tn, te = self.route.tangent_at(along_m)
        pn, pe = self.route.point_at(along_m)
        north = speed * tn + CROSS_GAIN * (pn - north_m)
        east = speed * te + CROSS_GAIN * (pe - east_m)
        # Never fly backwards along the route: a UAV ahead of its reference waits for it.
        if north * tn + east * te < 0:
            north, east = CROSS_GAIN * (pn - north_m), CROSS_GAIN * (pe - east_m)
        return clamp(Setpoint(north, east, _altitude_hold(down_m, self.limits), _yaw(tn, te)), self.limits)

    def to_point(self, target_north_m: float, target_east_m: float, north_m: float, east_m: float,
                 down_m: float, speed_mps: float | None = None) -> Setpoint:
        """Fly straight to a point at altitude, slowing down near it."""
        dn, de = target_north_m - north_m, target_east_m - east_m
        distance = math.hypot(dn, de)
        cruise = self.limits.max_speed_mps if speed_mps is None else speed_mps
        speed = min(cruise, math.sqrt(2.0 * BRAKING_MPS2 * distance), ARRIVE_GAIN * distance)
        if distance > 1e-6:
            north, east = dn / distance * speed, de / distance * speed
        else:
            north, east = 0.0, 0.0
        return clamp(Setpoint(north, east, _altitude_hold(down_m, self.limits), _yaw(dn, de)), self.limits)

    def hover(self, down_m: float) -> Setpoint:
        down = _altitude_hold(down_m, self.limits) if math.isfinite(down_m) else 0.0
        return clamp(Setpoint(0.0, 0.0, down, 0.0), self.limits)
