"""Streams velocity setpoints continuously, whatever the slot loop is doing.

The slot loop decides once a slot *what* to fly (a course, kept by `companion.flight.steering`); this
task asks the steering for the setpoint of the newest telemetry at a steady rate and sends it.
PX4 leaves OFFBOARD when setpoints stop for COM_OF_LOSS_T (1 s of the autopilot's time), so the rate
is set in autopilot time: 25 Hz of it, which is more on the wall clock when the mock runs faster than
real time (capped, to spare the CPU).

Nothing is sent on telemetry that is not fresh, nor after a silence of the link until the vehicle's
mode after it has been judged: PX4's offboard-loss failsafe clears as soon as setpoints reach it again
and puts the vehicle back in OFFBOARD (`src/modules/commander/failsafe/failsafe.cpp`
`checkStateAndMode`: the mode fallback, cleared `WhenConditionClears`), so a setpoint sent on old
telemetry, or the link's own re-send of the last one (`Vehicle.stop_setpoints`), would take the
vehicle back from the failsafe for a companion about to let go. A silence is `safety.link_silent`:
LINK_LOST_S of the autopilot's time since the newest snapshot arrived, or between two in a row (the
rule `LinkGaps` judges by). After one, the stream waits until `Authority.judged_after` says a snapshot
that arrived after it, past the link's recovery (LINK_RECOVERY_S, within which the autopilot's
HEARTBEAT tells its mode), left the vehicle with the companion; if the mode was another (the
failsafe's), the companion has let go by then and the stream sends nothing ever again.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass
from typing import Protocol

from companion.flight.safety import Authority, link_silent
from companion.vehicle.clock import AutopilotClock
from companion.vehicle.interface import Setpoint, Telemetry, Vehicle, VehicleError

log = logging.getLogger(__name__)

AUTOPILOT_HZ = 25.0
MAX_WALL_HZ = 250.0
MIN_WALL_HZ = 25.0
LONG_GAP_S = 0.05
"""Gaps longer than this (wall) are kept one by one (`StreamFigures.long_gaps`), to say what caused them."""
MAX_LONG_GAPS = 256



class SetpointSource(Protocol):
    """What the stream sends: `companion.flight.steering.Steering` in flight."""

    def setpoint(self, t: Telemetry) -> Setpoint | None:
        """The setpoint for the newest telemetry; None: nothing to send now."""
        ...


@dataclass(frozen=True)
class LongGap:
    """One gap past `LONG_GAP_S` between two setpoints in a row."""

    ended_wall_s: float
    """`time.monotonic()` when the setpoint that ended it was sent."""
    ended_autopilot_s: float
    """The autopilot's time then (`AutopilotClock.now`): which slot, which manoeuvre."""
    gap_ms: float


@dataclass(frozen=True)
class StreamFigures:
    setpoints: int
    wall_hz: float
    """Setpoints per wall second while streaming."""
    autopilot_hz: float
    """Setpoints per autopilot second (what the autopilot's offboard watchdog sees)."""
    max_gap_ms: float
    """Longest wall-clock gap between two setpoints in a row while streaming."""
    jitter_ms: float
    """Standard deviation of the gaps."""
    gaps_over_100ms: int = 0
    long_gaps: tuple[LongGap, ...] = ()
    """The first `MAX_LONG_GAPS` gaps past `LONG_GAP_S`, in order."""


class SetpointStream:
    def __init__(self, vehicle: Vehicle, clock: AutopilotClock, authority: Authority,
                 source: SetpointSource) -> None:
        self.vehicle = vehicle
        self.clock = clock
        self.authority = authority
        self.source = source
        # Running figures (a flight may last hours at 250 Hz: no list of every setpoint).
        self._sent = 0
        self._gap_count = 0
        self._gap_sum = 0.0
        self._gap_sum_squares = 0.0
        self._gap_max = 0.0
        self._gaps_over_100ms = 0
        self._long_gaps: list[LongGap] = []
        self._streaming_autopilot_s = 0.0
        self._run_began_s: float | None = None
        """Autopilot time of the first setpoint of the current unbroken run (None: not streaming)."""
        self._silence_from: float | None = None
        """When (wall) the newest snapshot before a silence of the link arrived, until the vehicle's mode
        after it is judged (None: no silence to wait out)."""
        self._seen_wall_s: float | None = None
        """When the newest snapshot the stream looked at arrived."""
        self._stopped_for_release = False
        self._task: asyncio.Task[None] | None = None

    def start(self) -> None:
        if self._task is None:
            self._task = asyncio.create_task(self._run(), name="setpoint-stream")

    async def stop(self) -> None:
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)

    def period_s(self) -> float:
        wall_hz = min(max(AUTOPILOT_HZ * self.clock.speedup, MIN_WALL_HZ), MAX_WALL_HZ)
        return 1.0 / wall_hz

    async def _run(self) -> None:
        next_at = time.monotonic()
        last: float | None = None
        while True:
            period = self.period_s()
            telemetry = self.vehicle.latest()
            setpoint = None
            if self.authority.released:
                if not self._stopped_for_release:  # not one more setpoint, not even the link's re-send
                    self._stopped_for_release = True
                    self.vehicle.stop_setpoints()
            elif telemetry is not None and self._may_send(telemetry):
                setpoint = self.source.setpoint(telemetry)
            if setpoint is not None:
                try:
                    await self.vehicle.set_velocity_ned(setpoint)
                except VehicleError as exc:
                    log.warning("%s", exc)
                now = time.monotonic()
                if last is not None:
                    gap = now - last
                    self._gap_count += 1
                    self._gap_sum += gap
                    self._gap_sum_squares += gap * gap
                    self._gap_max = max(self._gap_max, gap)
                    if gap > LONG_GAP_S:
                        self._gaps_over_100ms += gap > 0.1
                        if len(self._long_gaps) < MAX_LONG_GAPS:
                            self._long_gaps.append(LongGap(now, self._autopilot_now(), gap * 1000.0))
                    self._streaming_autopilot_s += gap * self.clock.speedup
                else:
                    self._run_began_s = self._autopilot_now()
                last = now
                self._sent += 1
            else:
                last = None  # a pause we chose (landed, charging, handed over) is not a gap
                self._run_began_s = None
            next_at += period
            delay = next_at - time.monotonic()
            if delay < -period:  # fell behind (a slow call): do not burst to catch up
                next_at = time.monotonic()
                delay = 0.0
            await asyncio.sleep(max(delay, 0.0))

    def _may_send(self, t: Telemetry) -> bool:
        """False while the telemetry is not fresh, and after a silence of the link until the vehicle's
        mode after it has been judged (see the module's docstring)."""
        now, speedup = time.monotonic(), self.clock.speedup
        seen, self._seen_wall_s = self._seen_wall_s, t.received_wall_s
        if seen is not None and self._silence_from is None and link_silent(seen, t.received_wall_s, speedup):
            # Back after a silence the stream did not see (it did not run): the same as one it saw.
            self._silence_from = seen
            self.vehicle.stop_setpoints()
            log.warning("telemetry resumed after %.1f s of the autopilot's time: no setpoint until the "
                        "vehicle's mode after the gap is known", (t.received_wall_s - seen) * speedup)
        if link_silent(t.received_wall_s, now, speedup):
            if self._silence_from is None:
                self._silence_from = t.received_wall_s
                self.vehicle.stop_setpoints()
                log.warning("no telemetry for %.1f s of the autopilot's time: setpoints stopped (the "
                            "autopilot's offboard-loss failsafe may take the vehicle)",
                            (now - t.received_wall_s) * speedup)
            return False
        if self._silence_from is not None:
            if not self.authority.judged_after(self._silence_from):
                return False
            log.info("the vehicle's mode after the gap is the companion's: setpoints again")
            self._silence_from = None
        return True

    def streaming_for_s(self) -> float:
        """Autopilot seconds the stream has been sending without a pause (0 when it is not)."""
        began = self._run_began_s
        if began is None or not math.isfinite(began):
            return 0.0
        return max(self._autopilot_now() - began, 0.0)

    def _autopilot_now(self) -> float:
        try:
            return self.clock.now()
        except RuntimeError:  # not seen yet: no autopilot time to place the gap at
            return math.nan

    def figures(self) -> StreamFigures:
        n, total = self._gap_count, self._gap_sum
        variance = max(self._gap_sum_squares / n - (total / n) ** 2, 0.0) if n > 1 else 0.0
        return StreamFigures(
            setpoints=self._sent,
            wall_hz=n / total if total > 0 else 0.0,
            autopilot_hz=n / self._streaming_autopilot_s if self._streaming_autopilot_s > 0 else 0.0,
            max_gap_ms=self._gap_max * 1000.0,
            jitter_ms=math.sqrt(variance) * 1000.0,
            gaps_over_100ms=self._gaps_over_100ms,
            long_gaps=tuple(self._long_gaps),
        )

