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
from itertools import pairwise

import numpy as np

from companion.vehicle.interface import Setpoint
from policies.world.flight import PLAN_ACCELERATION_FRACTION, Transit, units_per_slot_array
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
BRAKING_MPS2 = 2.5
"""Flying to a point, plan to stop at this deceleration: half PX4's default MPC_ACC_HOR (5 m/s²), so
that a vehicle lagging its setpoint still stops on the point instead of overshooting it."""
ARRIVE_GAIN = 1.0
"""1/s: within the last metres, the speed toward the point is this times the distance left."""


@dataclass(frozen=True)
class Limits:
    max_speed_mps: float
    """Horizontal: the scenario's highest `speeds_mps`, or its transit speed to the station if higher."""
    max_climb_mps: float
    """Up: the scenario's `vehicle.climb_mps` (PX4's MPC_Z_VEL_MAX_UP)."""
    max_descent_mps: float
    """Down: the scenario's `vehicle.descent_mps` (PX4's MPC_Z_VEL_MAX_DN)."""
    altitude_m: float

    @classmethod
    def of(cls, scenario: Scenario) -> Limits:
        return cls(max(*scenario.uav.speeds_mps, scenario.transit_speed_mps), scenario.vehicle.climb_mps,
                   scenario.vehicle.descent_mps, scenario.flight.altitude_m)


@dataclass(frozen=True)
class SlotPlan:
    """What one slot flies: from `start_along_m` at `speed_mps`, starting at autopilot time `start_s`.

    The model's slots are steps of speed. A vehicle changes speed at bounded acceleration, so the
    reference is the steps' position averaged over a window of `window_s` centred on now: each
    change of Δv becomes a ramp of Δv/window_s centred on its slot boundary, the reference is the
    model's wherever the speed has been steady for half a window on either side, and at a boundary
    it is `boundary_offset_m` off the location centre (behind when slowing, ahead when speeding up).
    `window_s` 0 flies the steps.
    """

    start_s: float
    start_along_m: float
    speed_mps: float
    duration_s: float
    next_speed_mps: float = 0.0
    """The speed of the slot after (the policy's decision there, known now), 0 when it will leave."""
    later_mps: tuple[float, ...] = ()
    """The speeds of the slots after that, nearest first (the last one holds beyond)."""
    earlier_mps: tuple[float, ...] = ()
    """The speeds of the slots before this one, nearest first (the last one holds beyond)."""
    window_s: float = 0.0

    def _speed_of_slot(self, i: int) -> float:
        """Step speed of slot i relative to this one (0 this, 1 the next, −1 the one before)."""
        if i == 0:
            return self.speed_mps
        if i > 0:
            ahead = (self.next_speed_mps, *self.later_mps)
            return ahead[min(i, len(ahead)) - 1]
        if not self.earlier_mps:
            return self.speed_mps
        return self.earlier_mps[min(-i, len(self.earlier_mps)) - 1]

    def step_speed(self, u: float) -> float:
        """The model's speed `u` seconds after the slot's start (a boundary belongs to the slot it ends)."""
        T = self.duration_s
        return self._speed_of_slot(math.ceil(u / T) - 1 if u > 0 else math.floor(u / T))

    def _step_position(self, u: float) -> float:
        """The steps' along-track distance from the start at `u` seconds after the slot's start."""
        T = self.duration_s
        i = math.floor(u / T)
        whole = 0.0
        if i >= 0:
            for j in range(i):
                whole += self._speed_of_slot(j) * T
        else:
            for j in range(i, 0):
                whole -= self._speed_of_slot(j) * T
        return whole + self._speed_of_slot(i) * (u - i * T)

    def _step_area(self, u0: float, u1: float) -> float:
        """∫ step position du over [u0, u1] (exact: the position is linear within each slot)."""
        T = self.duration_s
        cuts = [u0] + [k * T for k in range(math.floor(u0 / T) + 1, math.ceil(u1 / T))] + [u1]
        return sum((self._step_position(a) + self._step_position(b)) * (b - a) / 2.0
                   for a, b in pairwise(cuts))

    def smoothed(self, u: float) -> tuple[float, float]:
        """(distance from the start, speed) of the reference `u` seconds after the slot's start."""
        w = self.window_s
        if w <= 0.0:
            return self._step_position(u), self.step_speed(u)
        a, b = u - w / 2.0, u + w / 2.0
        return self._step_area(a, b) / w, (self._step_position(b) - self._step_position(a)) / w

    def reference(self, now_s: float) -> tuple[float, float]:
        """(along-track distance, speed) of the reference point at autopilot time `now_s`."""
        distance, speed = self.smoothed(max(now_s - self.start_s, 0.0))
        return self.start_along_m + distance, speed

    @property
    def boundary_offset_m(self) -> float:
        """Where the reference is at the slot's end, from the centre the model ends it at."""
        distance, _ = self.smoothed(self.duration_s)
        return distance - self._step_position(self.duration_s)


ENERGY_STEP_S = 0.02
"""Integration step of a plan's energy against the model's."""


def boundary_energy_units(plan: SlotPlan, scenario: Scenario) -> float:
    """Energy units the plan has used by the slot's end beyond what the model's steps cost: a ramp
    across a boundary spends before it what it saves after (the power model's `units_per_slot` of
    the speed, as the mock drains the battery), over the window's reach back."""
    if plan.window_s <= 0.0:
        return 0.0
    T, w = plan.duration_s, plan.window_s
    n = max(1, math.ceil(2.0 * w / ENERGY_STEP_S))
    u = T - 2.0 * w + (np.arange(n) + 0.5) * (2.0 * w / n)
    smooth = np.array([plan.smoothed(x)[1] for x in u])
    step = np.array([plan.step_speed(x) for x in u])
    extra = units_per_slot_array(scenario, smooth) - units_per_slot_array(scenario, step)
    return float(extra.sum() * (2.0 * w / n) / scenario.uav.slot_s)


def speed_change_window_s(scenario: Scenario) -> float:
    """The window that turns the largest change between levels into a ramp at the planned
    acceleration (`policies.world.flight.PLAN_ACCELERATION_FRACTION` of `vehicle.acceleration_mps2`)."""
    speeds = scenario.uav.speeds_mps
    accel = PLAN_ACCELERATION_FRACTION * scenario.vehicle.acceleration_mps2
    return (max(speeds) - min(speeds)) / accel


def clamp(setpoint: Setpoint, limits: Limits) -> Setpoint:
    """The setpoint within the limits; anything not finite becomes a hover."""
    values = (setpoint.north_mps, setpoint.east_mps, setpoint.down_mps)
    if not all(math.isfinite(v) for v in values):
        return Setpoint(0.0, 0.0, 0.0, setpoint.yaw_deg if math.isfinite(setpoint.yaw_deg) else 0.0)
    n, e, d = values
    horizontal = math.hypot(n, e)
    if horizontal > limits.max_speed_mps:
        n, e = n * limits.max_speed_mps / horizontal, e * limits.max_speed_mps / horizontal
    d = min(max(d, -limits.max_climb_mps), limits.max_descent_mps)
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

    def along_transit(self, transit: Transit, elapsed_s: float, north_m: float, east_m: float,
                      down_m: float) -> Setpoint:
        """The setpoint that flies `transit` `elapsed_s` after its start: the plan's velocity `LEAD_S`
        ahead (the vehicle lags its setpoints) and a pull toward the plan's present position; past
        the plan's end, its end point held."""
        (n, e, h), _ = transit.at(elapsed_s)
        _, (vn, ve, vu) = transit.at(elapsed_s + LEAD_S)
        north = vn + CROSS_GAIN * (n - north_m)
        east = ve + CROSS_GAIN * (e - east_m)
        down = -vu + ALTITUDE_GAIN * (-h - down_m)
        heading_n, heading_e = (vn, ve) if math.hypot(vn, ve) > 0.5 else (north, east)
        return clamp(Setpoint(north, east, down, _yaw(heading_n, heading_e)), self.limits)

    def hover(self, down_m: float) -> Setpoint:
        down = _altitude_hold(down_m, self.limits) if math.isfinite(down_m) else 0.0
        return clamp(Setpoint(0.0, 0.0, down, 0.0), self.limits)
