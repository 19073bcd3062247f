"""The flight world's time away and its energy, location by location (docs/flight-world.md).

In the paper's world the UAV leaves the route at e = 0 and is back, full, `z` slots later on
average. A vehicle does more: it brakes and flies to the station descending, hands the last metres
to PX4's LAND, is disarmed, waits for the swap (the geometric time of mean `z`), takes off, climbs
and flies back to the point it left. How long that takes and what it costs depends on where it
leaves. This module derives, for every global location `g`:

- `out_slots[g]`: slots from the one it leaves in to the one it docks in (landed and disarmed);
- `back_slots[g]`: slots from the swap to the slot it resumes the route in;
- `reserve[g]`: energy units it needs to leave from `g` and land with the battery reserve intact;
- `return_energy[g]`: the energy it resumes with (`E` minus the take-off, climb and flight back).

Each leg is planned as straight flight with trapezoidal speed profiles within the vehicle's
stated limits (`Scenario.vehicle`), then rounded up to whole slots with `slack_s` to spare: the
companion flies these plans and waits out what is left, so that the counts are the ones flown.
Energy follows the mock's power model, `units_per_slot` of the 3-D speed (one owner: the mock's
battery drains by this function).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from itertools import pairwise

import numpy as np
from numpy.typing import NDArray

from policies.world.route import RouteGeometry
from policies.world.scenario import Scenario

PLAN_ACCELERATION_FRACTION = 0.8
"""Plans accelerate at this fraction of the vehicle's limits: the rest is the tracking margin."""
VELOCITY_LAG_S = 0.3
"""How long a velocity step takes to be flown (the vehicle's velocity loop): added to each
commanded phase of PX4's own (take-off, landing) that the companion does not steer."""
ENERGY_STEP_S = 0.01
"""Integration step of a plan's energy."""


def units_per_slot(scenario: Scenario, speed_mps: float) -> float:
    """Energy units one slot costs at a steady 3-D `speed_mps`.

    Piecewise linear through the points (v_a, m_a) of the speed levels, extended beyond the fastest
    with the last slope; at or below the slowest level (hovering included) it costs m_0.
    """
    speeds, costs = scenario.uav.speeds_mps, scenario.uav.energy_cost
    if speed_mps <= speeds[0]:
        return float(costs[0])
    for (v0, m0), (v1, m1) in pairwise(zip(speeds, costs, strict=True)):
        if speed_mps <= v1:
            return m0 + (m1 - m0) * (speed_mps - v0) / (v1 - v0)
    if len(speeds) == 1:
        return costs[0] * speed_mps / speeds[0]
    slope = (costs[-1] - costs[-2]) / (speeds[-1] - speeds[-2])
    return costs[-1] + slope * (speed_mps - speeds[-1])


def units_per_slot_array(scenario: Scenario, speed_mps: NDArray[np.float64]) -> NDArray[np.float64]:
    """`units_per_slot` of many speeds at once."""
    speeds = np.array(scenario.uav.speeds_mps)
    costs = np.array(scenario.uav.energy_cost, dtype=float)
    inside = np.interp(speed_mps, speeds, costs)
    if len(speeds) == 1:
        beyond = costs[0] * speed_mps / speeds[0]
    else:
        beyond = costs[-1] + (costs[-1] - costs[-2]) / (speeds[-1] - speeds[-2]) * (speed_mps - speeds[-1])
    out: NDArray[np.float64] = np.where(speed_mps > speeds[-1], beyond, inside)
    return out


# --------------------------------------------------------------------------------------------
# Trapezoidal speed profiles


@dataclass(frozen=True)
class Profile:
    """Distance `distance_m` in `duration_s`: accelerate at `accel`, cruise at `cruise`, brake at `accel`."""

    distance_m: float
    accel: float
    cruise: float
    duration_s: float

    @staticmethod
    def fastest(distance_m: float, accel: float, top_speed: float) -> Profile:
        if distance_m <= 0:
            return Profile(0.0, accel, 0.0, 0.0)
        if distance_m <= top_speed**2 / accel:  # never reaches the top speed: a triangle
            peak = math.sqrt(accel * distance_m)
            return Profile(distance_m, accel, peak, 2.0 * peak / accel)
        return Profile(distance_m, accel, top_speed, distance_m / top_speed + top_speed / accel)

    def stretched(self, duration_s: float) -> Profile:
        """The same distance in `duration_s` (≥ this profile's), at the lower cruise speed that takes it."""
        if self.distance_m <= 0 or duration_s <= self.duration_s:
            return Profile(self.distance_m, self.accel, self.cruise, max(duration_s, self.duration_s))
        # d/v + v/a = T  →  v = (T − √(T² − 4d/a))·a/2, the smaller root.
        t, a, d = duration_s, self.accel, self.distance_m
        cruise = (t - math.sqrt(max(t * t - 4.0 * d / a, 0.0))) * a / 2.0
        return Profile(d, a, cruise, t)

    def speeds(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Speed at each of the times t."""
        if self.distance_m <= 0 or self.cruise <= 0:
            return np.zeros_like(t)
        t = np.clip(t, 0.0, self.duration_s)
        out: NDArray[np.float64] = np.minimum.reduce(
            [self.accel * t, np.full_like(t, self.cruise), self.accel * (self.duration_s - t)])
        return out

    def at(self, t: float) -> tuple[float, float]:
        """(distance covered, speed) at time t."""
        if self.distance_m <= 0 or self.cruise <= 0:
            return 0.0, 0.0
        t = min(max(t, 0.0), self.duration_s)
        ramp = self.cruise / self.accel
        if t < ramp:
            return 0.5 * self.accel * t * t, self.accel * t
        end = self.duration_s - ramp
        if t <= end:
            return 0.5 * self.accel * ramp * ramp + self.cruise * (t - ramp), self.cruise
        left = self.duration_s - t
        return self.distance_m - 0.5 * self.accel * left * left, self.accel * left


@dataclass(frozen=True)
class Transit:
    """A straight flight from `start` to `end` (north, east, height in m), braking first from the
    horizontal velocity it starts with; horizontal and vertical profiles end together."""

    start: tuple[float, float, float]
    start_velocity: tuple[float, float]
    end: tuple[float, float, float]
    brake_s: float
    horizontal: Profile
    vertical: Profile
    duration_s: float

    def at(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Planned position (north, east, height) and velocity (north, east, up) at time t from the start."""
        t = min(max(t, 0.0), self.duration_s)
        n, e, h = self.start
        vn0, ve0 = self.start_velocity
        if t < self.brake_s:  # braking along the starting velocity
            covered = (1.0 - 0.5 * t / self.brake_s) * t
            slow = 1.0 - t / self.brake_s
            north, east, vn, ve = n + vn0 * covered, e + ve0 * covered, vn0 * slow, ve0 * slow
        else:
            n, e = n + vn0 * 0.5 * self.brake_s, e + ve0 * 0.5 * self.brake_s
            dn, de = self.end[0] - n, self.end[1] - e
            dist = math.hypot(dn, de)
            s, v = self.horizontal.at(t - self.brake_s)
            un, ue = (dn / dist, de / dist) if dist > 1e-9 else (0.0, 0.0)
            north, east, vn, ve = n + un * s, e + ue * s, un * v, ue * v
        dh = self.end[2] - h
        s, v = self.vertical.at(t)
        sign = 1.0 if dh >= 0 else -1.0
        return (north, east, h + sign * s), (vn, ve, sign * v)

    def energy_units(self, scenario: Scenario) -> float:
        """Energy the plan costs, in units (`units_per_slot` of the 3-D speed, integrated)."""
        steps = max(1, math.ceil(self.duration_s / ENERGY_STEP_S))
        dt = self.duration_s / steps
        t: NDArray[np.float64] = (np.arange(steps, dtype=np.float64) + 0.5) * dt
        v0 = math.hypot(*self.start_velocity)
        braking = v0 * (1.0 - t / self.brake_s) if self.brake_s > 0 else np.zeros_like(t)
        later: NDArray[np.float64] = t - self.brake_s
        horizontal = np.where(t < self.brake_s, braking, self.horizontal.speeds(later))
        speed = np.hypot(horizontal, self.vertical.speeds(t))
        return float(units_per_slot_array(scenario, speed).sum() * dt / scenario.uav.slot_s)


def plan_transit(scenario: Scenario, start: tuple[float, float, float], start_velocity: tuple[float, float],
                 end: tuple[float, float, float]) -> Transit:
    """The plan the flight world states for one leg, within the scenario's vehicle limits."""
    vh = scenario.vehicle
    accel = PLAN_ACCELERATION_FRACTION * vh.acceleration_mps2
    vaccel = PLAN_ACCELERATION_FRACTION * vh.vertical_acceleration_mps2
    v0 = math.hypot(*start_velocity)
    brake_s = v0 / accel
    if brake_s > 0:
        bn = start[0] + start_velocity[0] * 0.5 * brake_s
        be = start[1] + start_velocity[1] * 0.5 * brake_s
    else:
        bn, be = start[0], start[1]
    horizontal = Profile.fastest(math.hypot(end[0] - bn, end[1] - be), accel, scenario.transit_speed_mps)
    dh = end[2] - start[2]
    vertical = Profile.fastest(abs(dh), vaccel, vh.climb_mps if dh > 0 else vh.descent_mps)
    duration = max(brake_s + horizontal.duration_s, vertical.duration_s)
    return Transit(start, start_velocity, end, brake_s, horizontal.stretched(duration - brake_s),
                   vertical.stretched(duration), duration)


# --------------------------------------------------------------------------------------------
# The time away, location by location


@dataclass(frozen=True)
class AwayLeg:
    """One location's time away, as planned."""

    g: int
    out_slots: int
    back_slots: int
    fly_out_s: float
    """Flying to the station (worst starting speed), until over it at the handover height."""
    land_s: float
    """PX4's LAND from the handover height to the ground."""
    land_command_s: float
    """When (seconds after the leaving slot's start) to hand over to LAND, so that the vehicle
    docks (lands and disarms) in the middle of its last out slot."""
    takeoff_s: float
    """PX4's TAKEOFF from the ground to the handover height."""
    fly_back_s: float
    out_units: float
    back_units: float


@dataclass(frozen=True)
class FlightAway:
    """The time away and its energy for every global location g, arrays of shape (G,)."""

    out_slots: NDArray[np.int64]
    back_slots: NDArray[np.int64]
    reserve: NDArray[np.int64]
    """Units needed to leave from g and land with the battery reserve intact."""
    return_energy: NDArray[np.int64]
    """e the UAV resumes the route with at g."""
    legs: tuple[AwayLeg, ...]


def location_point(scenario: Scenario, route: RouteGeometry, g: int) -> tuple[float, float]:
    """The centre of global location g, where the UAV leaves the route and comes back to."""
    return route.point_at((g + 0.5) * scenario.route.location_step_m)


def out_transit(scenario: Scenario, g: int, speed_mps: float) -> Transit:
    """Leaving the centre of g at `speed_mps` along the route, to above the station at the handover height."""
    route = RouteGeometry.of(scenario)
    n, e = location_point(scenario, route, g)
    tn, te = route.tangent_at((g + 0.5) * scenario.route.location_step_m)
    sn, se = scenario.flight.station_ned
    return plan_transit(scenario, (n, e, scenario.flight.altitude_m), (tn * speed_mps, te * speed_mps),
                        (sn, se, scenario.vehicle.handover_m))


def back_transit(scenario: Scenario, g: int) -> Transit:
    """From above the station at the handover height, at rest, to the centre of g at the route's altitude."""
    route = RouteGeometry.of(scenario)
    n, e = location_point(scenario, route, g)
    sn, se = scenario.flight.station_ned
    return plan_transit(scenario, (sn, se, scenario.vehicle.handover_m), (0.0, 0.0),
                        (n, e, scenario.flight.altitude_m))


def away_leg(scenario: Scenario, g: int) -> AwayLeg:
    vh, slot_s = scenario.vehicle, scenario.uav.slot_s
    hover = units_per_slot(scenario, 0.0) / slot_s  # units per second, airborne and still
    outs = [out_transit(scenario, g, v) for v in scenario.uav.speeds_mps]
    fly_out = max(t.duration_s for t in outs)
    land = vh.handover_m / vh.land_speed_mps + VELOCITY_LAG_S
    out_slots = math.ceil((fly_out + land + vh.disarm_s + vh.slack_s) / slot_s)
    land_command = (out_slots - 0.5) * slot_s - vh.disarm_s - land
    # Over the station from arrival to the landing command, hovering; then LAND's descent.
    out_units = max(t.energy_units(scenario) + hover * (land_command - t.duration_s) for t in outs)
    out_units += units_per_slot(scenario, vh.land_speed_mps) / slot_s * land

    back = back_transit(scenario, g)
    takeoff = vh.handover_m / vh.takeoff_speed_mps + VELOCITY_LAG_S
    # On the ground until the climb: the commands (rearm_s), and PX4's spool-up from the arm on
    # (COM_SPOOLUP_TIME), which runs meanwhile; nothing is drawn there.
    on_ground = max(vh.rearm_s, vh.spoolup_s)
    back_slots = math.ceil((on_ground + takeoff + back.duration_s + vh.slack_s) / slot_s)
    waiting = back_slots * slot_s - on_ground - takeoff - back.duration_s
    back_units = (units_per_slot(scenario, vh.takeoff_speed_mps) / slot_s * takeoff
                  + back.energy_units(scenario) + hover * waiting)
    return AwayLeg(g, out_slots, back_slots, fly_out, land, land_command, takeoff, back.duration_s,
                   out_units, back_units)


@lru_cache(maxsize=32)
def flight_away(scenario: Scenario) -> FlightAway:
    """The time away and its energy at every location of the scenario (cached per scenario)."""
    legs = tuple(away_leg(scenario, g) for g in range(scenario.G))
    E = scenario.E
    reserve = np.array([math.ceil(leg.out_units - 1e-9) for leg in legs], dtype=np.int64)
    back = np.array([leg.back_units for leg in legs])
    return_energy = np.clip(np.floor(E - back + 1e-9), 0, E).astype(np.int64)
    return FlightAway(
        out_slots=np.array([leg.out_slots for leg in legs], dtype=np.int64),
        back_slots=np.array([leg.back_slots for leg in legs], dtype=np.int64),
        reserve=reserve,
        return_energy=return_energy,
        legs=legs,
    )
