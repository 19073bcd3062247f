"""The battery, drained by the scenario's energy model.

The usable part (1 − battery_reserve) of the battery holds E energy units (policies.world.route). A slot of
`slot_s` seconds flown at speed level a (v_a m/s) costs m_a units. Between and beyond the levels the
cost per slot is piecewise linear in the vehicle's 3-D speed through the points (v_a, m_a); below
the slowest level, hovering included, it costs as the slowest level (m_0 per slot). Climbing and
descending therefore cost as horizontal flight at the same speed. On the ground (landed, armed or
not) the battery does not drain.
"""

from __future__ import annotations

from policies.world.flight import units_per_slot
from policies.world.route import battery_fraction_per_unit
from policies.world.scenario import Scenario

CELL_EMPTY_V = 3.5
CELL_FULL_V = 4.15
# Sag under load, volts per cell at the drain rate of the slowest level.
CELL_SAG_V = 0.05
DEFAULT_CAPACITY_MAH = 5000.0


class Battery:
    """The true state of charge, as a fraction of full, and what a PX4 battery monitor reports."""

    def __init__(self, scenario: Scenario, capacity_mah: float = DEFAULT_CAPACITY_MAH,
                 cells: int = 4) -> None:
        self.scenario = scenario
        self.capacity_mah = capacity_mah
        self.cells = cells
        self.fraction = 1.0
        self.unit_fraction = battery_fraction_per_unit(scenario)
        self._drain_per_s = 0.0

    def drain_rate(self, speed_mps: float) -> float:
        """Fraction of the battery per world second when flying at `speed_mps`."""
        return units_per_slot(self.scenario, speed_mps) * self.unit_fraction / self.scenario.uav.slot_s

    def step(self, dt: float, speed_mps: float, airborne: bool) -> None:
        self._drain_per_s = self.drain_rate(speed_mps) if airborne else 0.0
        self.fraction = max(self.fraction - self._drain_per_s * dt, 0.0)

    def set_fraction(self, fraction: float) -> None:
        self.fraction = min(max(fraction, 0.0), 1.0)

    def swap(self) -> None:
        self.fraction = 1.0

    @property
    def remaining_percent(self) -> int:
        return round(self.fraction * 100.0)

    @property
    def consumed_mah(self) -> int:
        return round((1.0 - self.fraction) * self.capacity_mah)

    @property
    def current_a(self) -> float:
        return self._drain_per_s * self.capacity_mah / 1000.0 * 3600.0

    @property
    def voltage_v(self) -> float:
        slowest = self.drain_rate(0.0)
        sag = CELL_SAG_V * (self._drain_per_s / slowest if slowest > 0 else 0.0)
        cell = CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * self.fraction - sag
        return self.cells * max(cell, 3.0)
