"""Corners: the fastest speed level a vehicle can fly from each location and stay where packets count.

A vehicle whose horizontal acceleration is bounded by `a` turns a corner of deflection θ (the angle
between the leg it leaves and the leg it joins) at speed v on an arc of radius at least v²/a. Flown
inside the corner, tangent to both legs, that arc's farthest point is r·(1 − cos(θ/2)) from the
route; the nodes are heard within `iot.radio_range_m` of it. So the corner's speed is

    v_c(θ) = √(a · radio_range_m / (1 − cos(θ/2)))

(90° at the mock's 5 m/s² planned at 80 %, 3 m: 6.4 m/s), and a slot may fly level `a` from location
g only if the vehicle can still brake from v_a to v_c before every corner ahead, starting at the
slot's end, and reach it accelerating out of every corner behind:

    v_a ≤ v_c                        for a corner inside the slot (start, end],
    v_a² ≤ v_c² + 2·a·(s_c − end)    for a corner at s_c beyond it,
    v_a² ≤ v_c² + 2·a·(start − s_c)  for a corner at s_c behind it (speeding up out of the turn).

`flown_levels(scenario)[g][a]` is the level flown at g when the policy says `a`: `a` if it passes, else
the fastest slower level that passes, else the slowest (what the vehicle flies through a corner too
sharp for any level, slowing down as it must). The flight world flies it (`Model.flown_level`),
and so does the companion (`companion.flight.speed_policy`): one owner for the rule, so the table
flown, the exact evaluation and the learners see the same slots (docs/flight-world.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

from policies.world.flight import PLAN_ACCELERATION_FRACTION
from policies.world.route import RouteGeometry
from policies.world.scenario import Scenario

STRAIGHT_RAD = 1e-6
"""Deflections below this are no corner."""


@dataclass(frozen=True)
class Corner:
    along_m: float
    """Along-track distance of the corner point from the route's start."""
    deflection_rad: float
    speed_mps: float
    """v_c: the fastest speed the vehicle turns it at and stays within the radio range."""


def corner_speed(scenario: Scenario, deflection_rad: float) -> float:
    """v_c(θ) of the module's docstring (infinite for a straight line)."""
    bend = 1.0 - math.cos(deflection_rad / 2.0)
    if bend <= 0.0:
        return math.inf
    accel = PLAN_ACCELERATION_FRACTION * scenario.vehicle.acceleration_mps2
    return math.sqrt(accel * scenario.iot.radio_range_m / bend)


def corners(scenario: Scenario) -> tuple[Corner, ...]:
    """The route's corners, in flight order (the closed route's first point included)."""
    route = RouteGeometry.of(scenario)
    points = scenario.flight.route_ned
    out: list[Corner] = []
    along = 0.0
    for i, (n, e) in enumerate(points):
        pn, pe = points[i - 1]
        nn, ne = points[(i + 1) % len(points)]
        incoming = math.atan2(e - pe, n - pn)
        outgoing = math.atan2(ne - e, nn - n)
        deflection = abs((outgoing - incoming + math.pi) % (2.0 * math.pi) - math.pi)
        if deflection > STRAIGHT_RAD and math.hypot(n - pn, e - pe) > 0 and math.hypot(nn - n, ne - e) > 0:
            out.append(Corner(along % route.length_m, deflection, corner_speed(scenario, deflection)))
        along += math.hypot(nn - n, ne - e)
    return tuple(out)


def _passes(scenario: Scenario, route_length_m: float, cs: tuple[Corner, ...], g: int, level: int) -> bool:
    step = scenario.route.location_step_m
    start = (g + 0.5) * step
    length = scenario.advance[level] * step
    v = scenario.uav.speeds_mps[level]
    accel = PLAN_ACCELERATION_FRACTION * scenario.vehicle.acceleration_mps2
    for c in cs:
        ahead = (c.along_m - start) % route_length_m  # in [0, length of the route)
        behind = route_length_m - ahead if ahead > 0.0 else 0.0
        beyond = ahead - length
        # Braking for the corner ahead from the slot's end, or accelerating out of the one behind
        # from its start (the change of speed is flown as a ramp across the slot's start).
        room = min(max(beyond, 0.0) if ahead > 0.0 else math.inf, behind)
        if v * v > c.speed_mps**2 + 2.0 * accel * room:
            return False
    return True


@lru_cache(maxsize=64)
def flown_levels(scenario: Scenario) -> tuple[tuple[int, ...], ...]:
    """`flown[g][a]`: the level flown from global location g when the policy says `a`, shape (G, A).

    `a` itself where it passes; else the fastest slower level that passes; else the slowest level.
    """
    cs = corners(scenario)
    length = RouteGeometry.of(scenario).length_m
    speeds = scenario.uav.speeds_mps
    slowest = min(range(scenario.A), key=lambda a: speeds[a])
    table = []
    for g in range(scenario.G):
        passing = [a for a in range(scenario.A) if _passes(scenario, length, cs, g, a)]
        row = []
        for a in range(scenario.A):
            slower = [b for b in passing if speeds[b] <= speeds[a]]
            row.append(max(slower, key=lambda b: speeds[b]) if slower else slowest)
        table.append(tuple(row))
    return tuple(table)
