"""The charging station: landed and disarmed on it, the battery is swapped after a random time.

Docked (landed, disarmed, within `DOCK_RADIUS_M` of the station) during slot j, the battery is
swapped at the end of slot j + N, N geometric on {1, 2, …} with mean z = charging.mean_slots: the
N slots after the docking slot are the model's CH(g) (docs/flight-world.md), so the swap lands on
a slot boundary.
Arming or leaving before the swap cancels it; the next docking draws a fresh time.
N is a common random number (`sitl_mock.draws`): the draw of the n-th swap (n = swaps done
before it) at the a-th docking for it, the same for every policy flown with the seed.
"""

from __future__ import annotations

import math

from policies.world.scenario import Scenario
from sitl_mock.draws import CommonDraws

DOCK_RADIUS_M = 2.0


class ChargingStation:
    def __init__(self, scenario: Scenario, draws: CommonDraws) -> None:
        self.north, self.east = scenario.flight.station_ned
        self.mean_slots = scenario.charging.mean_slots
        self.slot_s = scenario.uav.slot_s
        self.draws = draws
        self.swap_at: float | None = None
        self.docked_at: float | None = None
        self.swaps = 0
        self._swapped_while_docked = False
        self._dockings = 0
        """Dockings so far for the next swap (a cancelled one draws afresh)."""

    def draw_slots(self, swap: int, docking: int = 0) -> int:
        """The n-th swap's time at its a-th docking: geometric on {1, 2, …}, success 1/z (mean z)."""
        p = 1.0 / self.mean_slots
        if p >= 1.0:
            return 1
        u = 1.0 - self.draws.uniform("swap", swap, docking)  # in (0, 1]
        return max(1, math.ceil(math.log(u) / math.log(1.0 - p)))

    def distance(self, north: float, east: float) -> float:
        return math.hypot(north - self.north, east - self.east)

    def step(self, now: float, north: float, east: float, landed: bool, armed: bool,
             full: bool) -> int | None:
        """Advance to `now`; the number of slots the swap took when it happens now, else None."""
        # A full battery is not swapped (a vehicle booting on the station is ready).
        docked = landed and not armed and not full and self.distance(north, east) <= DOCK_RADIUS_M
        if not docked:
            self.swap_at = self.docked_at = None
            self._swapped_while_docked = False
            return None
        if self._swapped_while_docked:
            return None  # one swap per visit
        if self.swap_at is None:
            self.docked_at = now
            slots = self.draw_slots(self.swaps, self._dockings)
            self.swap_at = (math.floor(now / self.slot_s + 1e-9) + 1 + slots) * self.slot_s
            self._dockings += 1
        if now >= self.swap_at:
            assert self.docked_at is not None
            slots = round(self.swap_at / self.slot_s) - math.floor(self.docked_at / self.slot_s + 1e-9) - 1
            self.swap_at = self.docked_at = None
            self.swaps += 1
            self._dockings = 0
            self._swapped_while_docked = True
            return slots
        return None
