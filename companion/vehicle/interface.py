"""The companion's one narrow interface to the autopilot.

Everything the flight needs from a vehicle, and nothing more, so that a second link (pymavlink, for
signed links) can be added without touching the loop. `companion.vehicle.mavsdk_vehicle` implements it on
MAVSDK 4.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

from companion.vehicle.anchor import Frame, Home

log = logging.getLogger(__name__)


class FlightMode(Enum):
    """PX4's modes, as far as the companion cares to tell them apart."""

    UNKNOWN = "unknown"
    READY = "ready"
    TAKEOFF = "takeoff"
    HOLD = "hold"
    MISSION = "mission"
    RETURN_TO_LAUNCH = "return_to_launch"
    LAND = "land"
    OFFBOARD = "offboard"
    MANUAL = "manual"
    ALTCTL = "altctl"
    POSCTL = "posctl"
    OTHER = "other"


@dataclass(frozen=True)
class Setpoint:
    """One velocity setpoint in the LOCAL_NED frame, yaw in degrees from north."""

    north_mps: float
    east_mps: float
    down_mps: float
    yaw_deg: float


@dataclass(frozen=True)
class Telemetry:
    """One snapshot of what the autopilot says about itself.

    Any field may be absurd (NaN, stale); `companion.flight.state_mapping` judges it, never the link.
    """

    autopilot_time_s: float
    """The autopilot's clock (time since boot, in its world time: the mock's speedup shows here)."""
    north_m: float
    """Position in the scenario's frame once `Vehicle.set_frame` anchored it (the autopilot's own
    local frame before)."""
    east_m: float
    down_m: float
    velocity_north_mps: float
    velocity_east_mps: float
    velocity_down_mps: float
    battery_fraction: float | None
    """Remaining charge in [0, 1] as last reported (at `battery_time_s`); None when the autopilot does
    not know. `companion.flight.state_mapping.battery_at` carries it to another time."""
    battery_resolution: float
    """How coarse `battery_fraction` is (0.01 for an integer percent)."""
    flight_mode: FlightMode
    armed: bool
    in_air: bool
    received_wall_s: float
    """time.monotonic() when the newest part of this snapshot arrived (for staleness checks)."""
    battery_drain_per_s: float = 0.0
    """Battery fraction drawn per autopilot second at the reported current (0 when unknown)."""
    battery_time_s: float = math.nan
    """The autopilot time the battery reading stands for (NaN: the snapshot's own time)."""


@dataclass
class TelemetryParts:
    """What a link has heard so far, piece by piece as each message arrives; `snapshot` folds it into
    one `Telemetry` (both links, MAVSDK's and pymavlink's, keep one of these)."""

    time_s: float = math.nan
    """The autopilot's clock of the newest position (LOCAL_POSITION_NED's time_boot_ms)."""
    position: tuple[float, float, float, float, float, float] = (math.nan,) * 6
    """x, y, z, vx, vy, vz in the autopilot's local frame."""
    battery: tuple[float | None, float] = (None, 0.01)
    """Fraction (None: unknown) and its resolution."""
    battery_time_s: float = math.nan
    """Autopilot time of the last battery reading."""
    drain_per_s: float = 0.0
    """Fraction per autopilot second, from the reported current."""
    mode: FlightMode = FlightMode.UNKNOWN
    armed: bool = False
    in_air: bool = False

    def snapshot(self, frame: Frame, previous: Telemetry | None) -> Telemetry:
        """The snapshot now, positions in `frame`; a change of flight mode since `previous` is logged."""
        n, e, d, vn, ve, vd = self.position
        n, e = frame.to_scenario(n, e)
        fraction, resolution = self.battery
        snapshot = Telemetry(
            autopilot_time_s=self.time_s,
            north_m=n, east_m=e, down_m=d,
            velocity_north_mps=vn, velocity_east_mps=ve, velocity_down_mps=vd,
            battery_fraction=fraction, battery_resolution=resolution,
            flight_mode=self.mode, armed=self.armed, in_air=self.in_air,
            received_wall_s=time.monotonic(), battery_drain_per_s=self.drain_per_s,
            battery_time_s=self.battery_time_s,
        )
        if previous is not None and previous.flight_mode != snapshot.flight_mode:
            log.info("flight mode %s -> %s", previous.flight_mode.value, snapshot.flight_mode.value)
        return snapshot


COMMAND_ANSWER_S = 5.0
"""Wall seconds within which every `Vehicle` command returns or raises `VehicleError`, whatever the
link does (a lost autopilot, an answer that never comes): a stop never waits longer on a command."""


class VehicleError(RuntimeError):
    """A command to the vehicle failed; the message says which and why."""


class Vehicle(Protocol):
    async def connect(self, url: str, timeout_s: float = 20.0) -> None:
        """Open the link and wait for the autopilot's heartbeat."""
        ...

    async def wait_healthy(self, timeout_s: float = 30.0) -> None:
        """Wait until the autopilot reports it can be armed and knows its position."""
        ...

    async def arm(self) -> None: ...

    async def takeoff(self, altitude_m: float) -> None:
        """Take off to `altitude_m` above home and hover there (returns once commanded)."""
        ...

    async def land(self) -> None: ...

    async def hold(self) -> None:
        """Hand the vehicle to the autopilot's HOLD (loiter) mode; leaves OFFBOARD if in it."""
        ...

    async def start_offboard(self, first: Setpoint) -> None:
        """Set a first velocity setpoint, then switch to OFFBOARD."""
        ...

    async def set_velocity_ned(self, setpoint: Setpoint) -> None:
        """Send one velocity setpoint."""
        ...

    async def set_position_ned(self, north_m: float, east_m: float, down_m: float, yaw_deg: float) -> None:
        """Send one position setpoint (LOCAL_NED frame)."""
        ...

    def stop_setpoints(self) -> None:
        """Send no setpoint from now on, the link's own re-sends of the last one included (MAVSDK's
        offboard plugin re-sends it at 20 Hz), without a mode command; the next `set_velocity_ned` or
        `set_position_ned` sends again."""
        ...

    async def home(self, timeout_s: float = 15.0) -> Home:
        """The autopilot's home (HOME_POSITION), on earth and in its local frame."""
        ...

    def set_frame(self, frame: Frame) -> None:
        """From now on, hand positions on (and take position setpoints) in the scenario's frame."""
        ...

    def telemetry(self) -> AsyncIterator[Telemetry]:
        """Snapshots as they change (at the autopilot's position rate)."""
        ...

    def latest(self) -> Telemetry | None:
        """The newest snapshot, or None before the first one."""
        ...

    async def close(self) -> None: ...
