"""Speed level → velocity setpoint along the route, and flying to a point; every setpoint clamped.

Along the route the UAV follows a reference point that starts a slot at the centre of its location
and moves at `v_a` for the slot, so each slot ends at the centre of location `g + k_a`, as the model
says, even though the vehicle lags its setpoints. Flying at location centres keeps the reading of `g`
at slot boundaries away from location edges. The speed is the reference speed `LEAD_S` ahead (the
next slot's level is known a slot ahead: positions and energy are deterministic under the policy),
so a vehicle that tracks velocity with a lag changes speed on time, plus a pull toward the reference
along the track. The direction is toward a "carrot" on the route `LOOKAHEAD_S` of flight ahead of the
UAV's projection: it pulls the UAV back onto the route and starts turning before a corner, which a
vehicle with bounded acceleration cannot turn sharply (at 5 m/s² a 90° corner at v needs a radius of
about v²/5 m: the UAV leaves the route there by a few metres at 10–15 m/s, whatever the guidance).
Altitude is held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.vehicle.interface import Setpoint
from policies.world.route import RouteGeometry
from policies.world.scenario import Scenario

ALONG_GAIN = 1.0
"""1/s: how hard the UAV is pulled toward the slot's reference point along the track."""
LEAD_S = 0.5
"""s: how far ahead the reference speed is taken (the vehicle's velocity loop lags its setpoint)."""
LOOKAHEAD_S = 1.0
"""s of flight at the reference speed: how far ahead of the UAV the carrot is on the route."""
MIN_LOOKAHEAD_M = 1.0
CROSS_GAIN = 1.0
"""1/s: flying to a point, how hard the UAV is held on it."""
ALTITUDE_GAIN = 1.0
MAX_VERTICAL_MPS = 3.0
"""Climb and descent limit (PX4's MPC_Z_VEL_MAX_UP default)."""
BRAKING_MPS2 = 2.5
"""Flying to a point, plan to stop at this deceleration: half PX4's default MPC_ACC_HOR (5 m/s²), so
that a vehicle lagging its setpoint still stops on the point instead of overshooting it."""
ARRIVE_GAIN = 1.0
"""1/s: within the last metres, the speed toward the point is this times the distance left."""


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
    next_speed_mps: float = 0.0
    """The speed of the slot after (the policy's decision there, known now), 0 when it will leave."""

    def reference(self, now_s: float) -> tuple[float, float]:
        """(along-track distance, speed) of the reference point at autopilot time `now_s`."""
        elapsed = max(now_s - self.start_s, 0.0)
        if elapsed <= self.duration_s:
            return self.start_along_m + self.speed_mps * elapsed, self.speed_mps
        end = self.start_along_m + self.speed_mps * self.duration_s
        # Into the next slot (its start is late): carry on at the next slot's speed.
        return end + self.next_speed_mps * (elapsed - self.duration_s), self.next_speed_mps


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


def _altitude_hold(down_m: float, limits: Limits, altitude_m: float | None = None) -> float:
    target = limits.altitude_m if altitude_m is None else altitude_m
    return ALTITUDE_GAIN * (-target - down_m)


class Guidance:
    def __init__(self, scenario: Scenario) -> None:
        self.route = RouteGeometry.of(scenario)
        self.limits = Limits.of(scenario)

    def along_route(self, plan: SlotPlan, now_s: float, north_m: float, east_m: float, down_m: float,
                    along_m: float) -> Setpoint:
        """The setpoint that flies `plan` from the UAV's position (projected at `along_m`)."""
        reference, _ = plan.reference(now_s)
        _, speed_ahead = plan.reference(now_s + LEAD_S)
        length = self.route.length_m
        # Signed along-track gap, the route being closed.
        gap = (reference - along_m + length / 2) % length - length / 2
        # Never fly backwards along the route: a UAV ahead of its reference waits for it.
        speed = max(speed_ahead + ALONG_GAIN * gap, 0.0)
        carrot_n, carrot_e = self.route.point_at(along_m + max(speed_ahead * LOOKAHEAD_S, MIN_LOOKAHEAD_M))
        dn, de = carrot_n - north_m, carrot_e - east_m
        distance = math.hypot(dn, de)
        if distance < 1e-6:
            dn, de = self.route.tangent_at(along_m)
            distance = 1.0
        north, east = speed * dn / distance, speed * de / distance
        return clamp(Setpoint(north, east, _altitude_hold(down_m, self.limits), _yaw(dn, de)), self.limits)

    def to_point(self, target_north_m: float, target_east_m: float, north_m: float, east_m: float,
                 down_m: float, speed_mps: float | None = None, altitude_m: float | None = None
                 ) -> Setpoint:
        """Fly straight to a point at the route's altitude (or `altitude_m`), slowing down near it."""
        dn, de = target_north_m - north_m, target_east_m - east_m
        distance = math.hypot(dn, de)
        cruise = self.limits.max_speed_mps if speed_mps is None else speed_mps
        speed = min(cruise, math.sqrt(2.0 * BRAKING_MPS2 * distance), ARRIVE_GAIN * distance)
        if distance > 1e-6:
            north, east = dn / distance * speed, de / distance * speed
        else:
            north, east = 0.0, 0.0
        down = _altitude_hold(down_m, self.limits, altitude_m)
        return clamp(Setpoint(north, east, down, _yaw(dn, de)), self.limits)

    def hover(self, down_m: float) -> Setpoint:
        down = _altitude_hold(down_m, self.limits) if math.isfinite(down_m) else 0.0
        return clamp(Setpoint(0.0, 0.0, down, 0.0), self.limits)
