"""Who is flying: the companion only while the vehicle is in a mode it asked for.

A pilot or ground station may switch the vehicle away at any time. Then the companion stops
commanding at once, says so, and never switches back on its own (NOTES-mavlink.md, PX4's rules).
"""

from __future__ import annotations

import asyncio
import logging
import signal
from collections.abc import Callable
from dataclasses import dataclass

from companion.vehicle.interface import FlightMode

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Takeover:
    mode: FlightMode
    expected: frozenset[FlightMode]
    disarmed: bool = False
    """Disarmed while the companion flew it (not by a mode change)."""

    def describe(self) -> str:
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

    def observe(self, mode: FlightMode, armed: bool = True, in_air: bool = True) -> Takeover | None:
        """Judge a flight mode seen in telemetry; returns the takeover the first time one happens.

        A vehicle disarmed on the ground is commanded by nobody: PX4 changes its mode by itself there
        (after disarming it returns to the last mode a user chose, UserModeIntention::onDisarm), and
        that is no takeover. A disarm while the companion flies is one."""
        if self.takeover is not None:
            return None
        if self.flying and not armed:
            self.takeover = Takeover(mode, self.expected, disarmed=True)
            log.warning("%s; the companion stops commanding", self.takeover.describe())
            return self.takeover
        if not armed and not in_air:
            return None
        if self._settle_to is not None and mode in self._settle_to:
            self.expected, self._settle_to = self._settle_to, None
        if self.expected and mode not in self.expected:
            self.takeover = Takeover(mode, self.expected)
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
