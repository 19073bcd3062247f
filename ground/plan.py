"""What the ground must know of a UAV's world to show it: route, station, battery, reward, promise.

A companion announces it in a `plan` event when its flight starts (docs/ground.md). Until one has
(an older companion, or a ground that started after the announcement and lost its database), the
ground assumes the scenario named by `ground serve --scenario` (default `paper`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

from policies.world.scenario import Scenario


@dataclass(frozen=True)
class Plan:
    scenario: str
    battery_units: int
    """E: the battery in energy units (the slot reports' `energy` counts down from it)."""
    omega: float
    w1: float
    w2: float
    energy_cost: tuple[int, ...]
    """m_a per speed level: the energy a slot at that level costs."""
    speeds_mps: tuple[float, ...]
    route_ned: tuple[tuple[float, float], ...]
    station_ned: tuple[float, float]
    expected_gain: float | None = None
    """The policy's exact gain in the model: the promise the realized gain is set against."""

    @classmethod
    def of(cls, scenario: Scenario, expected_gain: float | None = None) -> Plan:
        return cls(scenario.name, scenario.E, scenario.reward.omega, scenario.reward.w1, scenario.reward.w2,
                   tuple(scenario.uav.energy_cost), tuple(scenario.uav.speeds_mps),
                   tuple((float(n), float(e)) for n, e in scenario.flight.route_ned),
                   (float(scenario.flight.station_ned[0]), float(scenario.flight.station_ned[1])),
                   expected_gain)

    @classmethod
    def from_event(cls, payload: str) -> Plan | None:
        """The plan a `plan` event announces, or None if it does not hold one (it is then ignored)."""
        try:
            d: dict[str, Any] = json.loads(payload)
            route = tuple((float(n), float(e)) for n, e in d["route_ned"])
            station = (float(d["station_ned"][0]), float(d["station_ned"][1]))
            costs = tuple(int(c) for c in d["energy_cost"])
            speeds = tuple(float(s) for s in d["speeds_mps"])
            gain = d.get("expected_gain")
            plan = cls(str(d["scenario"])[:64], int(d["battery_units"]), float(d["omega"]), float(d["w1"]),
                       float(d["w2"]), costs, speeds, route, station,
                       float(gain) if isinstance(gain, int | float) else None)
        except (KeyError, TypeError, ValueError, IndexError):
            return None
        if len(route) < 2 or not costs or len(costs) != len(speeds) or plan.battery_units <= 0:
            return None
        return plan

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
