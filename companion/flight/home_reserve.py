"""When to leave the route for the station: with the charge to get there and still land with PX4's LOW
threshold unused.

The model's energy 0 is the scenario's `battery_reserve`; but flying home (the transit, the descent to
the landing handover, PX4's LAND) costs charge the model does not count, and every swap must touch
down above PX4's `BAT_LOW_THR` (15 %). So at each slot's start the companion estimates what getting
home from here costs, flown the way it flies it (straight at the top speed while descending at
PX4's `MPC_Z_VEL_MAX_DN`, then LAND from the handover height at `MPC_LAND_SPEED`), priced with the
scenario's energy per speed, and leaves when one more slot at the top speed would leave less than
that plus the landing reserve.
"""

from __future__ import annotations

import math
from itertools import pairwise

from policies.world.route import battery_fraction_per_unit
from policies.world.scenario import Scenario

LANDING_RESERVE = 0.15
"""Charge to touch down with: PX4's BAT_LOW_THR default (src/lib/battery/battery_params_common.c)."""
SETTLE_S = 2.0
"""Braking onto the station and PX4's switch to LAND, at hover cost."""
MARGIN = 1.0
"""On the estimate, which is already an upper bound (the whole transit priced at the top speed, 2 s
to settle): against the mock it touches down 5 points above the reserve (bench/touchdown_charge.py)."""


def units_per_second(scenario: Scenario, speed_mps: float) -> float:
    """Energy units per second at `speed_mps`: piecewise linear through the levels (v_a, m_a / slot_s),
    the slowest level's below it (hovering, climbing, descending), extrapolated beyond the fastest."""
    speeds, costs = scenario.uav.speeds_mps, scenario.uav.energy_cost
    per_slot = float(costs[0])
    if speed_mps > speeds[0]:
        per_slot = float(costs[-1])
        for (v0, m0), (v1, m1) in pairwise(zip(speeds, costs, strict=True)):
            if speed_mps <= v1:
                per_slot = m0 + (m1 - m0) * (speed_mps - v0) / (v1 - v0)
                break
    return per_slot / scenario.uav.slot_s


def fraction_to_get_home(scenario: Scenario, north_m: float, east_m: float, height_m: float) -> float:
    """Battery fraction the flight home from (north, east, height) costs, landing included."""
    station_n, station_e = scenario.flight.station_ned
    top = max(scenario.uav.speeds_mps)
    cruise_s = math.hypot(north_m - station_n, east_m - station_e) / top
    vehicle = scenario.vehicle  # the handover, descent and LAND speeds the flight world states
    descent_s = max(height_m - vehicle.handover_m, 0.0) / vehicle.descent_mps
    land_s = min(height_m, vehicle.handover_m) / vehicle.land_speed_mps
    hover = units_per_second(scenario, 0.0)
    units = (units_per_second(scenario, top) * cruise_s
             + hover * (max(descent_s - cruise_s, 0.0) + land_s + SETTLE_S))
    return MARGIN * units * battery_fraction_per_unit(scenario)


def feasible(scenario: Scenario, landing_reserve: float = LANDING_RESERVE) -> bool:
    """Whether the scenario's battery can keep the landing reserve and still fly the route: getting
    home from its farthest corner, plus the reserve, must leave at least half the battery for the route.
    (`tiny`, a 12-second battery for tests, cannot: it flies to the model's energy 0 alone.)"""
    height = scenario.flight.altitude_m
    worst = max(fraction_to_get_home(scenario, n, e, height) for n, e in scenario.flight.route_ned)
    return worst + landing_reserve <= 0.5


def must_go_home(scenario: Scenario, fraction: float, north_m: float, east_m: float, height_m: float,
                 landing_reserve: float = LANDING_RESERVE) -> bool:
    """True when one more slot at the top speed would leave too little to get home and land with
    `landing_reserve` left."""
    one_slot = units_per_second(scenario, max(scenario.uav.speeds_mps)) * scenario.uav.slot_s
    after = fraction - one_slot * battery_fraction_per_unit(scenario)
    return after < fraction_to_get_home(scenario, north_m, east_m, height_m) + landing_reserve
