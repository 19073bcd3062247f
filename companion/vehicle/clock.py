"""The autopilot's clock, read from its telemetry and extrapolated between messages.

Slots follow the autopilot's time, not the companion's wall clock. The mock's world may run faster
than the wall clock (its `--speedup K`); the companion measures that speedup off the autopilot's clock
(autopilot seconds per wall second), unless it is given up front (`companion fly --speedup K`). This
class is the one owner of that figure: the vehicle link and the flight both read it here.
"""

from __future__ import annotations

import asyncio
import math
import time

# Measure the speedup over at least this much wall time before believing it.
MIN_SPEEDUP_WINDOW_S = 0.5


class AutopilotClock:
    def __init__(self, speedup: float | None = None) -> None:
        self.speedup = speedup if speedup is not None else 1.0
        """Autopilot seconds per wall second: given, or measured (1.0 until measured)."""
        self._fixed = speedup is not None
        self._first: tuple[float, float] | None = None  # autopilot s, wall s
        self._last: tuple[float, float] | None = None

    def observe(self, autopilot_s: float, wall_s: float) -> None:
        """A telemetry message stamped `autopilot_s` arrived at monotonic `wall_s`."""
        if not (math.isfinite(autopilot_s) and math.isfinite(wall_s)):
            return
        if self._last is not None and autopilot_s < self._last[0] - 1.0:
            # The autopilot rebooted (its clock went back): start measuring again.
            self._first = None
        if self._first is None:
            self._first = (autopilot_s, wall_s)
        self._last = (autopilot_s, wall_s)
        if not self._fixed:
            span_wall = wall_s - self._first[1]
            if span_wall >= MIN_SPEEDUP_WINDOW_S:
                self.speedup = max((autopilot_s - self._first[0]) / span_wall, 1e-3)

    @property
    def started(self) -> bool:
        return self._last is not None

    def now(self) -> float:
        """Autopilot seconds now (extrapolated from the newest message)."""
        if self._last is None:
            raise RuntimeError("the autopilot clock has not been seen yet")
        autopilot_s, wall_s = self._last
        return autopilot_s + (time.monotonic() - wall_s) * self.speedup

    def wall_seconds(self, autopilot_s: float) -> float:
        """How long `autopilot_s` autopilot seconds last on the wall clock."""
        return autopilot_s / self.speedup

    async def sleep_until(self, autopilot_s: float) -> None:
        # Re-check after each sleep: the speedup estimate and the newest message may move the target.
        while True:
            remaining = self.wall_seconds(autopilot_s - self.now())
            if remaining <= 0:
                return
            await asyncio.sleep(min(remaining, 0.05))
