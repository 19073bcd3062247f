"""Two flights with one seed see the same swap times and packets, whatever else they did.

Through the mock's MAVLink interface (a pymavlink ground station): flight A hovers 2 slots over
the route before landing on the station, flight B 6; both then take off on the fresh battery and
hover over the same cell. The swap takes as many slots in both, and the k-th slot over the route
on battery 1 draws as many packets in both (the draws are keyed by battery and slot on it, not by
a stream that B's extra slots would have advanced).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import pytest
from mock_autopilot import MockAutopilot
from mock_clients import GroundStation
from pymavlink import mavutil
from test_ground_station import AUTO, HOLD, OFFBOARD, start_mock, take_off

from companion.ports import free_port
from policies.world.scenario import load

pytestmark = pytest.mark.slow  # two real flights: ~10 s of wall time
M = mavutil.mavlink
TINY = load("tiny")
ALTITUDE_M = 3.0
STATION = (*TINY.flight.station_ned, -ALTITUDE_M)
# Over the route's third leg, (10, 10) → (0, 10): along-track 25 m, cell 1 (the dense one).
OVER_CELL_1 = (5.0, 10.0, -ALTITUDE_M)
SLOTS_ON_BATTERY_1 = 8


@dataclass(frozen=True)
class Flight:
    swap_slots: int
    packets_battery_0: list[int]
    packets_battery_1: list[int]
    cells_battery_1: list[int]


def fly_until(gcs: GroundStation, send: Callable[[], None] | None, done: Callable[[], bool],
              what: str, timeout_s: float = 30.0) -> None:
    """Keep streaming `send` (if any) until the mock's state says `done`."""
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, f"not {what} within {timeout_s} s"
        gcs.pump(0.1, send=send)


def over_route(mock: MockAutopilot, after_t: float = -1.0) -> list[dict[str, Any]]:
    return [s for s in mock.truth("slot") if s["over_route"] and s["t"] > after_t]


def hover_over_route(gcs: GroundStation, mock: MockAutopilot, slots: int, after_t: float) -> None:
    def hover() -> None:
        gcs.position_setpoint(*OVER_CELL_1)

    gcs.pump(0.3, send=hover)  # PX4 enters OFFBOARD only with setpoints flowing
    assert gcs.set_mode(OFFBOARD) == M.MAV_RESULT_ACCEPTED
    fly_until(gcs, hover, lambda: len(over_route(mock, after_t)) >= slots, f"{slots} slots over the route")


def fly(factory: Callable[..., MockAutopilot], slots_before_charging: int) -> Flight:
    gcs = GroundStation(free_port())
    try:
        mock = start_mock(factory, gcs, speedup=5.0, seed=5)
        gcs.conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", ALTITUDE_M, M.MAV_PARAM_TYPE_REAL32)
        gcs.wait("PARAM_VALUE", condition=lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        take_off(gcs)
        hover_over_route(gcs, mock, slots_before_charging, after_t=-1.0)

        def at_station() -> bool:
            status = mock.status()
            return math.hypot(status["north"] - STATION[0], status["east"] - STATION[1]) < 0.3

        fly_until(gcs, lambda: gcs.position_setpoint(*STATION), at_station, "over the station")
        assert gcs.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
        fly_until(gcs, None, lambda: bool(mock.events("battery_swapped")), "swapped")
        swap = mock.events("battery_swapped")[0]
        assert gcs.set_mode(AUTO, HOLD) == M.MAV_RESULT_ACCEPTED  # PX4 does not arm in LAND
        take_off(gcs)
        hover_over_route(gcs, mock, SLOTS_ON_BATTERY_1, after_t=swap["t"])
        battery_0 = over_route(mock)[:slots_before_charging]
        battery_1 = over_route(mock, after_t=swap["t"])[:SLOTS_ON_BATTERY_1]
        mock.stop()
        return Flight(swap["slots"], [s["packets_slot"] for s in battery_0],
                      [s["packets_slot"] for s in battery_1], [s["cell"] for s in battery_1])
    finally:
        gcs.close()


def test_flights_with_one_seed_see_common_random_numbers(
        mock_autopilot_factory: Callable[..., MockAutopilot]) -> None:
    a = fly(mock_autopilot_factory, slots_before_charging=2)
    b = fly(mock_autopilot_factory, slots_before_charging=6)
    assert a.swap_slots == b.swap_slots
    assert a.packets_battery_0 == b.packets_battery_0[:2]
    assert a.cells_battery_1 == b.cells_battery_1 == [1] * SLOTS_ON_BATTERY_1
    assert a.packets_battery_1 == b.packets_battery_1
    assert sum(a.packets_battery_1) > 0
