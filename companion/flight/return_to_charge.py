"""Return-to-charge: at energy 0, remember the route point, fly to the station, land, wait for the
swap, take off, fly back to that point and resume. The model's CH(g) remembers g; so does this.

A pure state machine: `step` takes what the vehicle shows and says what to do next, so it can be
tested without a vehicle. Each change of phase comes back as an `RtcEvent` to report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from policies.world.scenario import Scenario

ARRIVE_RADIUS_M = 1.0
"""Horizontal distance within which a point counts as reached."""
SETTLED_SPEED_MPS = 1.0
"""... and the speed below which the UAV counts as stopped there."""
ALTITUDE_TOLERANCE_M = 1.0
# The handover height is the scenario's `vehicle.handover_m` (docs/flight-world.md): flying to the
# station the UAV descends to it on the way, then PX4's LAND takes the last metres (PX4 lands at
# MPC_LAND_SPEED below 5 m: descending during the transit saves most of the landing); taking off,
# the companion takes the climb over from PX4's TAKEOFF (MPC_TKO_SPEED) once that high.


class Phase(Enum):
    TO_STATION = "to_station"
    LANDING = "landing"
    CHARGING = "charging"
    TAKING_OFF = "taking_off"
    TO_ROUTE = "to_route"
    RESUMED = "resumed"


class Do(Enum):
    """What the flight should do now. FLY_TO and WAIT hold until the next step; the others are
    commands to issue once, on entering their phase."""

    FLY_TO = "fly_to"
    LAND = "land"
    WAIT = "wait"
    TAKE_OFF = "take_off"
    RESUME = "resume"


@dataclass(frozen=True)
class RoutePoint:
    """Where the UAV left the route: the model's g, and the point in the world to come back to."""

    global_location: int
    along_m: float
    north_m: float
    east_m: float


@dataclass(frozen=True)
class Observation:
    north_m: float
    east_m: float
    down_m: float
    speed_mps: float
    in_air: bool
    full: bool
    """The battery is full again (the swap is done)."""


@dataclass(frozen=True)
class Instruction:
    do: Do
    target_north_m: float = math.nan
    target_east_m: float = math.nan
    target_altitude_m: float | None = None
    """Flying to a point: the height to fly at (None: the route's altitude)."""


@dataclass(frozen=True)
class RtcEvent:
    phase: Phase
    details: dict[str, float | int | str]


class ReturnToCharge:
    def __init__(self, scenario: Scenario, left_at: RoutePoint) -> None:
        self.station = scenario.flight.station_ned
        self.altitude_m = scenario.flight.altitude_m
        self.handover_m = scenario.vehicle.handover_m
        self.left_at = left_at
        self.phase = Phase.TO_STATION
        self.events: list[RtcEvent] = [
            RtcEvent(Phase.TO_STATION, {"g": left_at.global_location, "along_m": round(left_at.along_m, 2)})
        ]

    def _enter(self, phase: Phase, **details: float | int | str) -> None:
        self.phase = phase
        self.events.append(RtcEvent(phase, dict(details)))

    def _arrived(self, obs: Observation, north: float, east: float) -> bool:
        return (math.hypot(obs.north_m - north, obs.east_m - east) <= ARRIVE_RADIUS_M
                and obs.speed_mps <= SETTLED_SPEED_MPS)

    def step(self, obs: Observation) -> Instruction:
        station_n, station_e = self.station
        if self.phase is Phase.TO_STATION:
            low = -obs.down_m <= self.handover_m + ALTITUDE_TOLERANCE_M / 2
            if low and self._arrived(obs, station_n, station_e):
                self._enter(Phase.LANDING)
                return Instruction(Do.LAND)
            return Instruction(Do.FLY_TO, station_n, station_e, self.handover_m)
        if self.phase is Phase.LANDING:
            if not obs.in_air:
                self._enter(Phase.CHARGING)
            return Instruction(Do.WAIT)
        if self.phase is Phase.CHARGING:
            if obs.full:
                self._enter(Phase.TAKING_OFF)
                return Instruction(Do.TAKE_OFF)
            return Instruction(Do.WAIT)
        if self.phase is Phase.TAKING_OFF:
            if obs.in_air and -obs.down_m >= min(self.handover_m, self.altitude_m - ALTITUDE_TOLERANCE_M):
                self._enter(Phase.TO_ROUTE, g=self.left_at.global_location)
                return Instruction(Do.FLY_TO, self.left_at.north_m, self.left_at.east_m)
            return Instruction(Do.WAIT)
        if self.phase is Phase.TO_ROUTE:
            at_altitude = abs(-obs.down_m - self.altitude_m) <= ALTITUDE_TOLERANCE_M
            if at_altitude and self._arrived(obs, self.left_at.north_m, self.left_at.east_m):
                self._enter(Phase.RESUMED, g=self.left_at.global_location)
                return Instruction(Do.RESUME)
            return Instruction(Do.FLY_TO, self.left_at.north_m, self.left_at.east_m)
        return Instruction(Do.RESUME)

    def take_events(self) -> list[RtcEvent]:
        """The phase changes since the last call."""
        events, self.events = self.events, []
        return events
