"""Who is flying: the companion only while the vehicle is in a mode it asked for.

A pilot or ground station may switch the vehicle away at any time. Then the companion stops
commanding at once, says so, and never switches back on its own (NOTES-mavlink.md, PX4's rules).

So may the autopilot itself when the link drops: with no setpoint for COM_OF_LOSS_T, PX4's
offboard-loss failsafe takes the vehicle (`src/modules/commander/failsafe/failsafe.cpp`,
`checkModeFallback`). The companion sees that mode only once the link is back, right after a gap in
its telemetry (`LinkGaps`); it lets go just the same, but says the link was lost, not that a pilot
took over.
"""

from __future__ import annotations

import asyncio
import logging
import math
import signal
from collections.abc import Callable
from dataclasses import dataclass

from companion.vehicle.interface import FlightMode

log = logging.getLogger(__name__)

LINK_LOST_S = 1.0
"""Autopilot seconds without telemetry after which the link counts as lost: PX4's default
COM_OF_LOSS_T (`src/modules/commander/commander_params.c`), so setpoints sent meanwhile may not have
reached it either, and its offboard-loss failsafe may have the vehicle."""
LINK_RECOVERY_S = 2.0
"""Autopilot seconds after telemetry resumes from such a gap within which a mode the companion did not
ask for is put down to the link's loss: the mode is in PX4's 1 Hz HEARTBEAT, so the first one after
the gap may come a second after the first position."""
STALE_SLOTS_TO_GIVE_UP = 3
"""Slots in a row without fresh telemetry (or a trustworthy state) before the companion gives up:
outcome `telemetry_lost`."""
STALE_STEER_MIN_WALL_S = 0.5
"""Wall seconds without telemetry after which a snapshot no longer steers (a hover instead), however
fast the autopilot's clock runs: a busy machine may leave the newest message unread that long."""


def link_silent(since_wall_s: float, now_wall_s: float, speedup: float) -> bool:
    """Whether `since_wall_s` .. `now_wall_s` (wall clock) is a silence of LINK_LOST_S or more of the
    autopilot's time at `speedup`: the one rule for a lost link (`LinkGaps`, `SetpointStream`)."""
    return (now_wall_s - since_wall_s) * speedup >= LINK_LOST_S


def stale_steer_after_s(speedup: float) -> float:
    """Wall seconds after which the newest snapshot is too old to steer on: LINK_LOST_S of the
    autopilot's time, at least STALE_STEER_MIN_WALL_S."""
    return max(LINK_LOST_S / speedup, STALE_STEER_MIN_WALL_S)


class LinkGaps:
    """Watches when the snapshots arrive: says when one comes shortly after a silence of LINK_LOST_S or
    more of the autopilot's time (the link was lost, and is back).

    Measured on the wall clock at the autopilot's speedup, not by the autopilot's stamps: the first
    message after a gap may be a HEARTBEAT (the new mode, with the old position's time), and a silence
    of the companion's own (a starved process) stops its setpoints just as a lost link does."""

    def __init__(self) -> None:
        self._last_wall_s: float | None = None
        self._gap_s = 0.0
        self._resumed_wall_s: float | None = None

    def seen(self, received_wall_s: float, speedup: float) -> float | None:
        """The silence (autopilot seconds) this snapshot comes within LINK_RECOVERY_S after, or None."""
        last, self._last_wall_s = self._last_wall_s, received_wall_s
        if last is not None and link_silent(last, received_wall_s, speedup):
            self._gap_s, self._resumed_wall_s = (received_wall_s - last) * speedup, received_wall_s
        resumed = self._resumed_wall_s
        if resumed is not None and (received_wall_s - resumed) * speedup <= LINK_RECOVERY_S:
            return self._gap_s
        return None


@dataclass(frozen=True)
class Takeover:
    mode: FlightMode
    expected: frozenset[FlightMode]
    disarmed: bool = False
    """Disarmed while the companion flew it (not by a mode change)."""
    link_gap_s: float | None = None
    """Seen right after the link was silent this long (autopilot seconds): the link's loss, most likely
    answered by the autopilot's offboard-loss failsafe."""

    @property
    def kind(self) -> str:
        """The event that says so: `link_lost`, `disarmed` or `pilot_takeover`."""
        if self.link_gap_s is not None:
            return "link_lost"
        return "disarmed" if self.disarmed else "pilot_takeover"

    @property
    def outcome(self) -> str:
        """The flight's outcome: `telemetry_lost` after a lost link, else the kind."""
        return "telemetry_lost" if self.link_gap_s is not None else self.kind

    def describe(self) -> str:
        if self.link_gap_s is not None:
            now = "disarmed" if self.disarmed else f"in {self.mode.value}"
            return (f"the link was lost for {self.link_gap_s:.1f} s of the autopilot's time (no telemetry, "
                    f"and the companion's setpoints could not reach it) and the vehicle is now {now}: the "
                    "autopilot's offboard-loss failsafe (or someone else) has the vehicle")
        if self.disarmed:
            return ("vehicle disarmed while the companion flew it: a ground station, a pilot or the "
                    "autopilot's failsafe has the vehicle")
        wanted = ", ".join(sorted(m.value for m in self.expected))
        return (f"vehicle switched to {self.mode.value} (the companion expected {wanted}): a pilot, a "
                "ground station or the autopilot's failsafe has the vehicle")


class Authority:
    """The modes the companion's last command can leave the vehicle in; anything else is a takeover.

    Nothing is judged before the companion's first command (a vehicle found in POSCTL on the ground,
    or handed over with --take-over, has not been taken from it); each command names the modes it can
    lead to, the mode the vehicle was in when it was given included.
    """

    def __init__(self) -> None:
        self.expected: frozenset[FlightMode] = frozenset()
        self.takeover: Takeover | None = None
        self._settle_to: frozenset[FlightMode] | None = None
        self.flying = False
        """The companion flies the vehicle (armed, in the air, by its commands): a disarm now is
        someone else's doing (a ground station's force-disarm, a failsafe)."""
        self.judged_wall_s = -math.inf
        """When (time.monotonic()) the newest snapshot judged to leave the vehicle with the companion
        arrived, outside a lost link's recovery (`LinkGaps`: LINK_RECOVERY_S after the link is back,
        by when the autopilot's HEARTBEAT has told its mode after the gap)."""

    @property
    def released(self) -> bool:
        """True once someone else has the vehicle: from then on the companion commands nothing."""
        return self.takeover is not None

    def expect(
        self, modes: set[FlightMode] | frozenset[FlightMode], *, settle_to: set[FlightMode] | None = None
    ) -> None:
        """Allow `modes` from now on; with `settle_to`, narrow to those once one of them is seen
        (switching to OFFBOARD, the old mode shows for a moment; once OFFBOARD shows, only it is ours)."""
        self.expected = frozenset(modes)
        self._settle_to = frozenset(settle_to) if settle_to is not None else None

    def judged_after(self, wall_s: float) -> bool:
        """Whether a snapshot that arrived after `wall_s` has been judged, outside a lost link's
        recovery, to leave the vehicle with the companion (`SetpointStream` resumes only then)."""
        return self.takeover is None and self.judged_wall_s > wall_s

    def observe(self, mode: FlightMode, armed: bool = True, in_air: bool = True, *,
                after_link_gap_s: float | None = None,
                received_wall_s: float | None = None) -> Takeover | None:
        """Judge a flight mode seen in telemetry; returns the takeover the first time one happens.

        A vehicle disarmed on the ground is commanded by nobody: PX4 changes its mode by itself there
        (after disarming it returns to the last mode a user chose, UserModeIntention::onDisarm), and
        that is no takeover. A disarm while the companion flies is one. `after_link_gap_s`: the snapshot
        came right after the link was silent that long (`LinkGaps`): a takeover then is the link's loss.
        `received_wall_s`: when the snapshot arrived (`judged_wall_s`)."""
        takeover = self._judge(mode, armed, in_air, after_link_gap_s)
        if self.takeover is None and after_link_gap_s is None and received_wall_s is not None:
            self.judged_wall_s = max(self.judged_wall_s, received_wall_s)
        return takeover

    def _judge(self, mode: FlightMode, armed: bool, in_air: bool,
               after_link_gap_s: float | None) -> Takeover | None:
        if self.takeover is not None:
            return None
        if self.flying and not armed:
            self.takeover = Takeover(mode, self.expected, disarmed=True, link_gap_s=after_link_gap_s)
            log.warning("%s; the companion stops commanding", self.takeover.describe())
            return self.takeover
        if not armed and not in_air:
            return None
        if self._settle_to is not None and mode in self._settle_to:
            self.expected, self._settle_to = self._settle_to, None
        if self.expected and mode not in self.expected:
            self.takeover = Takeover(mode, self.expected, link_gap_s=after_link_gap_s)
            log.warning("%s; the companion stops commanding, and will not switch back",
                        self.takeover.describe())
            return self.takeover
        return None


def on_stop_signals(stop: Callable[[str], None]) -> None:
    """Call `stop(signal name)` on SIGINT and SIGTERM (the flight then hands the vehicle back: in HOLD
    if the companion was flying it in OFFBOARD; the autopilot's own LAND or RTL is left alone)."""
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop, sig.name)
