"""Local NED metres ↔ latitude/longitude around a fixed origin (flat earth: routes are a few hundred m)."""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6_378_137.0


@dataclass(frozen=True)
class Origin:
    """A geodetic anchor: PX4 SITL's default home near Zürich (PX4_HOME_LAT/LON/ALT), ground 488 m AMSL."""

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_m: float = 488.0

    def to_global(self, north: float, east: float, down: float) -> tuple[float, float, float]:
        """(lat°, lon°, altitude AMSL m) of a point `north`, `east`, `down` metres from the anchor."""
        lat = self.lat_deg + math.degrees(north / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))))
        return lat, lon, self.alt_m - down
