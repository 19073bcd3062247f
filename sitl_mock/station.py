"""The charging station: landed and disarmed on it, the battery is swapped after a random time.

The time from docking (landed, disarmed, within `DOCK_RADIUS_M` of the station) to the swap is
N slots, N geometric on {1, 2, …} with mean z = charging.mean_slots, as in the model's CH(g).
Arming or leaving before the swap cancels it; the next docking draws a fresh time.
"""

from __future__ import annotations

import math
import random

from policies.world.scenario import Scenario

DOCK_RADIUS_M = 2.0


class ChargingStation:
    def __init__(self, scenario: Scenario, rng: random.Random) -> None:
        self.north, self.east = scenario.flight.station_ned
        self.mean_slots = scenario.charging.mean_slots
        self.slot_s = scenario.uav.slot_s
        self.rng = rng
        self.swap_at: float | None = None
        self.docked_at: float | None = None
        self.swaps = 0
        self._swapped_while_docked = False

    def draw_slots(self) -> int:
        """Geometric on {1, 2, …} with success probability 1/z (mean z)."""
        p = 1.0 / self.mean_slots
        if p >= 1.0:
            return 1
        u = 1.0 - self.rng.random()  # in (0, 1]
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
            self.swap_at = now + self.draw_slots() * self.slot_s
        if now >= self.swap_at:
            assert self.docked_at is not None
            slots = round((self.swap_at - self.docked_at) / self.slot_s)
            self.swap_at = self.docked_at = None
            self.swaps += 1
            self._swapped_while_docked = True
            return slots
        return None
