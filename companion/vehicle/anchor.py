"""The scenario's frame on a real PX4: where the route is in the frame the autopilot reports.

PX4's EKF2 puts LOCAL_POSITION_NED's origin where it got its first position fix (about where it
booted), and its home where it last armed on the ground. The scenario places the route and the
station in metres of its own frame. The companion anchors the two at home: home is the station, so
a scenario point p is at local `home + (p − station)`. Home must be where the station is on
earth (HOME_POSITION's latitude/longitude), and the vehicle must stand at home before it flies:
otherwise the route would be flown somewhere else, and the companion refuses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6_378_137.0
PX4_SITL_HOME = (47.397742, 8.545594)
"""PX4 SITL's default home (PX4_HOME_LAT/LON): where the shipped scenarios put their station."""
HOME_TOLERANCE_M = 5.0
"""How far home may be from the station (GNSS error), and the vehicle from home, before refusing."""


class AnchorError(ValueError):
    """Home is not at the station, or the vehicle is not at home: the message says by how much."""


@dataclass(frozen=True)
class Home:
    """HOME_POSITION: on earth, and in the autopilot's local frame."""

    latitude_deg: float
    longitude_deg: float
    north_m: float
    east_m: float


@dataclass(frozen=True)
class Frame:
    """Local NED (the autopilot's) = scenario NED + offset."""

    offset_north_m: float = 0.0
    offset_east_m: float = 0.0

    def to_scenario(self, north_m: float, east_m: float) -> tuple[float, float]:
        return north_m - self.offset_north_m, east_m - self.offset_east_m

    def to_local(self, north_m: float, east_m: float) -> tuple[float, float]:
        return north_m + self.offset_north_m, east_m + self.offset_east_m


def ground_distance_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Metres between two latitude/longitude points a few hundred metres apart (flat earth)."""
    north = math.radians(b[0] - a[0]) * EARTH_RADIUS_M
    east = math.radians(b[1] - a[1]) * EARTH_RADIUS_M * math.cos(math.radians(a[0]))
    return math.hypot(north, east)


def anchor(home: Home, station_ned: tuple[float, float], station_lat_lon: tuple[float, float],
           tolerance_m: float = HOME_TOLERANCE_M) -> Frame:
    """The frame that puts the scenario's station at home; `AnchorError` if home is not the station."""
    if not all(math.isfinite(x) for x in (home.latitude_deg, home.longitude_deg, home.north_m, home.east_m)):
        raise AnchorError(f"the autopilot's home is not known ({home})")
    off = ground_distance_m(station_lat_lon, (home.latitude_deg, home.longitude_deg))
    if off > tolerance_m:
        raise AnchorError(
            f"home ({home.latitude_deg:.7f}, {home.longitude_deg:.7f}) is {off:.1f} m from the station "
            f"({station_lat_lon[0]:.7f}, {station_lat_lon[1]:.7f}; tolerance {tolerance_m:g} m): the route "
            "would be flown in the wrong place; boot and arm the vehicle on the station, or pass --station")
    return Frame(home.north_m - station_ned[0], home.east_m - station_ned[1])


def check_at_home(station_ned: tuple[float, float], north_m: float, east_m: float,
                  tolerance_m: float = HOME_TOLERANCE_M) -> None:
    """The vehicle (in the scenario's frame) stands on the station, ready to take off; else `AnchorError`."""
    away = math.hypot(north_m - station_ned[0], east_m - station_ned[1])
    if not away <= tolerance_m:
        raise AnchorError(f"the vehicle is {away:.1f} m from home, the station (tolerance "
                          f"{tolerance_m:g} m): it takes off only from the station")
