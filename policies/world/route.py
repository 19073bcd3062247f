"""From the air to the model (SPEC.md): the route in local NED metres, and battery ↔ energy units.

The mock autopilot and the companion both use this module, so that the world the mock flies and
the world the companion maps telemetry into cannot drift apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from policies.world.scenario import Scenario


@dataclass(frozen=True)
class Projection:
    along_m: float
    """s: along-track distance from the route's first corner, in [0, length)."""
    cross_m: float
    """Distance from the route (always ≥ 0)."""
    north_m: float
    east_m: float
    """The closest point on the route."""


class RouteGeometry:
    """The closed polyline through the scenario's corner points, flown in the order given."""

    def __init__(self, corners: tuple[tuple[float, float], ...], location_step_m: float = math.nan) -> None:
        if len(corners) < 2:
            raise ValueError("a route needs at least 2 corner points")
        self.corners = corners
        self.location_step_m = location_step_m
        """δ, the length of one location (NaN for a route drawn without a scenario)."""
        self._legs: list[tuple[float, float, float, float, float]] = []  # n0, e0, dn, de, length
        self._starts: list[float] = []
        s = 0.0
        for i, (n0, e0) in enumerate(corners):
            n1, e1 = corners[(i + 1) % len(corners)]
            length = math.hypot(n1 - n0, e1 - e0)
            self._legs.append((n0, e0, n1 - n0, e1 - e0, length))
            self._starts.append(s)
            s += length
        self.length_m = s

    @classmethod
    def of(cls, scenario: Scenario) -> RouteGeometry:
        return cls(scenario.flight.route_ned, scenario.route.location_step_m)

    def location_centre_along_m(self, global_location: int) -> float:
        """Along-track distance of the centre of location g: (g + ½)·δ."""
        return (global_location + 0.5) * self.location_step_m

    def location_centre(self, global_location: int) -> tuple[float, float]:
        """(north, east) of the centre of location g, where the model's slots start and end."""
        return self.point_at(self.location_centre_along_m(global_location))

    def _leg_at(self, along_m: float) -> tuple[int, float]:
        s = along_m % self.length_m
        for i in range(len(self._legs) - 1, -1, -1):
            if s >= self._starts[i]:
                return i, s - self._starts[i]
        return 0, s

    def point_at(self, along_m: float) -> tuple[float, float]:
        """(north, east) of the route point at along-track distance s (wrapping around)."""
        i, t = self._leg_at(along_m)
        n0, e0, dn, de, length = self._legs[i]
        f = t / length if length > 0 else 0.0
        return n0 + f * dn, e0 + f * de

    def tangent_at(self, along_m: float) -> tuple[float, float]:
        """Unit direction of flight (north, east) at along-track distance s."""
        i, _ = self._leg_at(along_m)
        _, _, dn, de, length = self._legs[i]
        return (dn / length, de / length) if length > 0 else (1.0, 0.0)

    def project(self, north_m: float, east_m: float, near_along_m: float | None = None) -> Projection:
        """The closest route point to (north, east).

        With `near_along_m`, ties and near-ties (a UAV close to a corner where two legs meet, or
        over a point the route passes twice) go to the point nearest along the track to the last
        known one, so that the along-track distance does not jump.
        """
        best: tuple[float, float, float, float, float] | None = None  # score, cross, s, n, e
        for (n0, e0, dn, de, length), start in zip(self._legs, self._starts, strict=True):
            if length <= 0:
                continue
            t = ((north_m - n0) * dn + (east_m - e0) * de) / (length * length)
            t = min(max(t, 0.0), 1.0)
            pn, pe = n0 + t * dn, e0 + t * de
            cross = math.hypot(north_m - pn, east_m - pe)
            s = (start + t * length) % self.length_m
            score = cross
            if near_along_m is not None:
                gap = abs((s - near_along_m + self.length_m / 2) % self.length_m - self.length_m / 2)
                score = cross + 1e-3 * gap
            if best is None or score < best[0] - 1e-9:
                best = (score, cross, s, pn, pe)
        assert best is not None
        return Projection(along_m=best[2], cross_m=best[1], north_m=best[3], east_m=best[4])


def global_location(scenario: Scenario, along_m: float) -> int:
    """g = ⌊s/δ⌋, wrapped into [0, G)."""
    g = math.floor((along_m % scenario.route.length_m) / scenario.route.location_step_m)
    return min(max(g, 0), scenario.G - 1)


def energy_units(scenario: Scenario, battery_fraction: float) -> int:
    """e = ⌊(b − b_r)/(1 − b_r) · E⌋ clipped to [0, E]; e = 0 starts return-to-charge."""
    b_r = scenario.flight.battery_reserve
    e = math.floor((battery_fraction - b_r) / (1.0 - b_r) * scenario.E + 1e-9)
    return min(max(e, 0), scenario.E)


def battery_fraction_per_unit(scenario: Scenario) -> float:
    """How much battery fraction one energy unit is: the usable part (1 − b_r) holds E units."""
    return (1.0 - scenario.flight.battery_reserve) / scenario.E
