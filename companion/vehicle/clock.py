"""The autopilot's clock, read from its telemetry and extrapolated between messages.

Slots follow the autopilot's time, not the companion's wall clock, so the mock's `--speedup K` (its
world K× the wall clock) needs no flag: the rate of the autopilot's clock against the wall clock is
measured. `time_scale` gives it up front (and is used until enough telemetry has been seen).
"""

from __future__ import annotations

import asyncio
import math
import time

# Measure the clock rate over at least this much wall time before believing it.
MIN_RATE_WINDOW_S = 0.5


class AutopilotClock:
    def __init__(self, time_scale: float | None = None) -> None:
        self.rate = time_scale if time_scale is not None else 1.0
        self._fixed = time_scale is not None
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
            if span_wall >= MIN_RATE_WINDOW_S:
                self.rate = max((autopilot_s - self._first[0]) / span_wall, 1e-3)

    @property
    def started(self) -> bool:
        return self._last is not None

    def now(self) -> float:
        """Autopilot seconds now (extrapolated from the newest message)."""
        if self._last is None:
            raise RuntimeError("the autopilot clock has not been seen yet")
        autopilot_s, wall_s = self._last
        return autopilot_s + (time.monotonic() - wall_s) * self.rate

    def wall_seconds(self, autopilot_s: float) -> float:
        """How long `autopilot_s` autopilot seconds last on the wall clock."""
        return autopilot_s / self.rate

    async def sleep_until(self, autopilot_s: float) -> None:
        # Re-check after each sleep: the rate estimate and the newest message may move the target.
        while True:
            remaining = self.wall_seconds(autopilot_s - self.now())
            if remaining <= 0:
                return
            await asyncio.sleep(min(remaining, 0.05))
