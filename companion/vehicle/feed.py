"""What both links do between hearing the autopilot and handing its snapshots on.

`TelemetryFeed` holds what a link has heard (`TelemetryParts`, filled piece by piece as messages
arrive), folds it into one `Telemetry` snapshot in the scenario's frame each time the link says
something changed (`publish`), and hands the newest on to whoever waits: `snapshots()` (what
`Vehicle.telemetry` returns), `latest()`, `wait_change()`; a battery reading goes in with
`publish_battery`, and HOME_POSITION is kept beside (`home`, `wait_home`). `MavsdkVehicle` and
`PymavlinkVehicle` each own one; they differ in what they hear and when they publish, never in how a
snapshot reaches the flight. `stop_tasks` ends a link's background tasks on close.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator

from companion.vehicle.anchor import Frame, Home
from companion.vehicle.battery import BatteryReading
from companion.vehicle.interface import Telemetry, TelemetryParts, VehicleError


class TelemetryFeed:
    """One link's snapshots: folded from `parts` in `frame`, the newest kept, every waiter woken."""

    def __init__(self) -> None:
        self.parts = TelemetryParts()
        """The raw pieces the snapshot is folded from (the link writes them, then calls `publish`)."""
        self.frame = Frame()
        """The scenario's frame positions are handed on in (the autopilot's own before `set_frame`)."""
        self._latest: Telemetry | None = None
        self._changed = asyncio.Event()
        self.home: Home | None = None
        """HOME_POSITION as the autopilot last sent it (the link writes it)."""

    def publish(self) -> None:
        """A new snapshot from the parts as they are now (a change of flight mode is logged), and every
        waiter woken."""
        self._latest = self.parts.snapshot(self.frame, self._latest)
        self._changed.set()

    def publish_battery(self, reading: BatteryReading, time_s: float) -> None:
        """A battery reading, stamped `time_s` (the autopilot's clock on arrival, NaN before it is
        known), published."""
        # Stamped on arrival, not with the newest position's time: the battery and the position of
        # one autopilot tick may arrive in either order, and a tick's drain is a tenth of a unit.
        self.parts.battery_time_s = time_s
        self.parts.drain_per_s = reading.drain_per_s
        self.parts.battery = (reading.fraction, reading.resolution)
        self.publish()

    async def wait_home(self, timeout_s: float) -> Home:
        """HOME_POSITION once heard (PX4 sends it once it has a position); VehicleError after
        `timeout_s` wall seconds without."""
        deadline = time.monotonic() + timeout_s
        while self.home is None:
            if time.monotonic() > deadline:
                raise VehicleError(f"no HOME_POSITION within {timeout_s:g} s")
            await asyncio.sleep(0.05)
        return self.home

    def set_frame(self, frame: Frame) -> None:
        """Positions in `frame` from now on; the newest snapshot, if any, is published again in it."""
        self.frame = frame
        if self._latest is not None:
            self.publish()

    def latest(self) -> Telemetry | None:
        """The newest snapshot, or None before the first one."""
        return self._latest

    def has_position(self) -> bool:
        """Whether a snapshot with the autopilot's time (a LOCAL_POSITION_NED) has been published."""
        return self._latest is not None and math.isfinite(self._latest.autopilot_time_s)

    async def wait_change(self) -> None:
        """Until the next `publish` after this call."""
        self._changed.clear()
        await self._changed.wait()

    async def snapshots(self) -> AsyncIterator[Telemetry]:
        """The newest snapshot after each change (at the autopilot's position rate, and more)."""
        while True:
            await self.wait_change()
            if self._latest is not None:
                yield self._latest


async def stop_tasks(tasks: list[asyncio.Task[None]]) -> None:
    """Cancel a link's background tasks and wait for each to end (whatever it raises); the list is
    emptied."""
    for task in tasks:
        task.cancel()
    for task in tasks:
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await task
    tasks.clear()
