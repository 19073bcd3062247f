"""Faults on request, for the companion's tests: scheduled on the command line or sent at run time.

Every fault is a `Fault(kind, at_s, args)`; times and durations are world seconds. Kinds:

- `link_drop` (`duration_s`, default 5): the MAVLink links go silent both ways.
- `gps_glitch` (`north_m`, `east_m`, default 30, 0; `duration_s`, default 10): reported positions
  jump by the offset; the true position does not move.
- `battery_unknown` (`duration_s`, default 10): the battery reports -1 % and unknown readings.
- `battery_jump` (`to`, a fraction, or `by`, a signed change of fraction): the true charge jumps.
- `battery_misreport` (`to`, a fraction; `duration_s`, default forever): the battery monitor reports
  `to` (percent and mAh consumed) while the true charge goes on draining (a bad sensor, a bad
  calibration).
- `refuse_offboard` (`times`, default 1): the next `times` requests for OFFBOARD are refused
  (TEMPORARILY_REJECTED), as PX4 refuses one that comes before it counts the stream as alive.
- `pilot_takeover`: a pilot switches the vehicle to POSCTL (holds position, sticks centred).
- `iot_stop` (`duration_s`, default forever): the IoT nodes stop sending.

A fault may also wait for a state of the vehicle (`when`, after `at_s` if both are given), judged by
the mock at each step of its world, so that a test's fault falls where it means it to whenever the
test got round to sending it (a loaded machine delays the test, not the world):

- `offboard_over_route`: armed, in the air, in OFFBOARD, within `over_route_m` of the route and
  `ROUTE_ALTITUDE_TOLERANCE_M` of its altitude: a companion flying its slots, not landing, charging
  or taking off.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

KINDS: dict[str, dict[str, float]] = {
    "link_drop": {"duration_s": 5.0},
    "gps_glitch": {"north_m": 30.0, "east_m": 0.0, "duration_s": 10.0},
    "battery_unknown": {"duration_s": 10.0},
    "battery_jump": {"to": math.nan, "by": math.nan},
    "battery_misreport": {"to": 1.0, "duration_s": math.inf},
    "refuse_offboard": {"times": 1.0},
    "pilot_takeover": {},
    "iot_stop": {"duration_s": math.inf},
}


CONDITIONS = ("offboard_over_route",)
"""The states a fault may wait for (`Fault.when`)."""

ROUTE_ALTITUDE_TOLERANCE_M = 1.0
"""How far from the route's altitude the vehicle still flies the route (`offboard_over_route`): well
inside the height (2 m) at which the companion hands a landing to PX4, so that no LAND is due
within a second of world time."""


class FaultError(ValueError):
    """A fault request that cannot be understood; the message says what and where."""


@dataclass(frozen=True)
class Fault:
    kind: str
    at_s: float | None
    """World time to start; None: at once."""
    args: dict[str, float] = field(default_factory=dict)
    when: str | None = None
    """A state (one of `CONDITIONS`) to wait for, from `at_s` on; None: none."""

    def arg(self, name: str) -> float:
        return self.args.get(name, KINDS[self.kind][name])


def _checked(kind: str, at_s: float | None, args: dict[str, Any], where: str,
             when: str | None = None) -> Fault:
    if kind not in KINDS:
        raise FaultError(f"{where}: unknown fault {kind!r} (expected one of {', '.join(KINDS)})")
    clean: dict[str, float] = {}
    for name, value in args.items():
        if name not in KINDS[kind]:
            allowed = ", ".join(KINDS[kind]) or "none"
            raise FaultError(f"{where}: {kind} takes no argument {name!r} (arguments: {allowed})")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise FaultError(f"{where}: {kind} {name}={value!r} is not a number") from None
        if math.isnan(number) or (name == "duration_s" and number < 0):
            raise FaultError(f"{where}: {kind} {name}={value!r} is not a valid value")
        clean[name] = number
    if kind == "battery_jump" and ("to" in clean) == ("by" in clean):
        raise FaultError(f"{where}: battery_jump needs exactly one of to=FRACTION or by=CHANGE")
    if at_s is not None and not (math.isfinite(at_s) and at_s >= 0):
        raise FaultError(f"{where}: start time {at_s!r} must be a non-negative number of seconds")
    if when is not None and when not in CONDITIONS:
        expected = ", ".join(CONDITIONS)
        raise FaultError(f"{where}: unknown condition when={when!r} (expected one of {expected})")
    return Fault(kind, at_s, clean, when)


def parse_schedule_entry(text: str) -> Fault:
    """`AT:KIND[:NAME=VALUE,...]`, e.g. `30:link_drop:duration_s=5` or `12:pilot_takeover`."""
    where = f"--fault {text!r}"
    parts = text.split(":", 2)
    if len(parts) < 2:
        raise FaultError(f"{where}: expected AT:KIND[:NAME=VALUE,...]")
    try:
        at_s = float(parts[0])
    except ValueError:
        raise FaultError(f"{where}: start time {parts[0]!r} is not a number") from None
    args: dict[str, Any] = {}
    if len(parts) == 3 and parts[2]:
        for item in parts[2].split(","):
            name, eq, value = item.partition("=")
            if not eq:
                raise FaultError(f"{where}: argument {item!r} is not NAME=VALUE")
            args[name.strip()] = value.strip()
    return _checked(parts[1].strip(), at_s, args, where)


def parse_request(request: dict[str, Any], where: str = "control") -> Fault:
    """A control-channel request `{"fault": KIND, "at": S, "when": CONDITION (both optional),
    NAME: VALUE, ...}`."""
    kind = request.get("fault")
    if not isinstance(kind, str):
        raise FaultError(f"{where}: a fault request needs \"fault\": KIND")
    at = request.get("at")
    if at is not None and (isinstance(at, bool) or not isinstance(at, int | float)):
        raise FaultError(f"{where}: \"at\" must be a number of world seconds, got {at!r}")
    when = request.get("when")
    if when is not None and not isinstance(when, str):
        raise FaultError(f"{where}: \"when\" must be one of {', '.join(CONDITIONS)}, got {when!r}")
    args = {k: v for k, v in request.items() if k not in ("fault", "at", "when")}
    return _checked(kind, None if at is None else float(at), args, where, when)


@dataclass
class FaultEffects:
    """What the active faults do at a moment; the autopilot asks every step."""

    link_down_until: float = -math.inf
    gps_offset: tuple[float, float] = (0.0, 0.0)
    gps_until: float = -math.inf
    battery_unknown_until: float = -math.inf
    iot_stopped_until: float = -math.inf
    battery_reported: float | None = None
    battery_misreport_until: float = -math.inf
    offboard_refusals: int = 0

    def link_down(self, now: float) -> bool:
        return now < self.link_down_until

    def gps_glitch(self, now: float) -> tuple[float, float]:
        return self.gps_offset if now < self.gps_until else (0.0, 0.0)

    def battery_unknown(self, now: float) -> bool:
        return now < self.battery_unknown_until

    def iot_stopped(self, now: float) -> bool:
        return now < self.iot_stopped_until

    def misreported_battery(self, now: float) -> float | None:
        """The fraction the battery monitor reports instead of the truth, if it lies now."""
        return self.battery_reported if now < self.battery_misreport_until else None


class FaultSchedule:
    """Pending faults in start order; `due(now, holds)` hands over those whose time has come and
    whose condition, if any, `holds` now."""

    def __init__(self, faults: list[Fault]) -> None:
        self._pending = sorted(faults, key=lambda f: f.at_s or 0.0)

    def add(self, fault: Fault) -> None:
        self._pending.append(fault)
        self._pending.sort(key=lambda f: f.at_s or 0.0)

    def due(self, now: float, holds: Callable[[str], bool] = lambda when: True) -> list[Fault]:
        ready = [f for f in self._pending if (f.at_s or 0.0) <= now and (f.when is None or holds(f.when))]
        self._pending = [f for f in self._pending if f not in ready]
        return ready

    def __len__(self) -> int:
        return len(self._pending)
