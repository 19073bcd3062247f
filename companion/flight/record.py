"""What a flight leaves behind and whom it tells: slot records, the result, the reporting interfaces."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol

from companion.flight.setpoint_stream import StreamFigures
from policies.io.finite_json import dumps_finite

log = logging.getLogger(__name__)


class Reporting(Protocol):
    """What the flight tells the world (MQTT in `companion.report.reporter`); must never block the flight."""

    def slot(self, report: dict[str, Any]) -> None: ...

    def event(self, kind: str, details: dict[str, Any]) -> None: ...


class PacketCounting(Protocol):
    def packets_in_slot(self, slot: int) -> int: ...

    def stored_count(self) -> int: ...

    def quarantined_count(self) -> int: ...

    def unstored_count(self) -> int: ...


class LogReporting:
    """Reporting into Python logging only (no broker)."""

    def slot(self, report: dict[str, Any]) -> None:
        log.debug("slot %s", report)

    def event(self, kind: str, details: dict[str, Any]) -> None:
        log.info("event %s %s", kind, details)


@dataclass(frozen=True)
class SlotRecord:
    """One slot as the companion saw and flew it."""

    slot: int
    autopilot_time_s: float
    kind: str
    """"route" (a decision was taken), "depleted" (e = 0: leaving), "away" (charging, transit), "no_state"."""
    global_location: int | None = None
    cell: int | None = None
    location: int | None = None
    energy: int | None = None
    speed_level: int | None = None
    along_m: float | None = None
    cross_m: float | None = None
    faults: tuple[str, ...] = ()


@dataclass
class FlightResult:
    outcome: str
    """"done", "pilot_takeover", "disarmed", "stopped:<signal>", "telemetry_lost" (no telemetry, or
    the autopilot's failsafe seen right after a lost link), "position_jump" or "vehicle_error: ..."."""
    records: list[SlotRecord] = field(default_factory=list)
    away_slots: list[int] = field(default_factory=list)
    """Per charge: slots from the depleted slot (included) to resumption on the route."""
    charges: int = 0
    stream: StreamFigures | None = None
    first_slot: int | None = None
    end_slot: int | None = None
    """The slot at which the flight ended (not flown)."""


class FlightLog:
    """Where each slot's record goes: the result, the reporting (with the packets of the slot
    before), and the slot log file (JSON lines) when one is asked for."""

    def __init__(self, result: FlightResult, reporting: Reporting, packets: PacketCounting | None,
                 slot_log: Path | None) -> None:
        self.result = result
        self.reporting = reporting
        self.packets = packets
        self.slot_log_path = slot_log
        self._file: IO[str] | None = None
        self.observers: list[Callable[[dict[str, Any]], None]] = []
        """Called with every line of the slot log, in order (the adaptive learner reads them)."""

    def open(self) -> None:
        if self.slot_log_path is not None:
            self._file = self.slot_log_path.open("w", encoding="utf-8")

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def record(self, record: SlotRecord) -> None:
        self.result.records.append(record)
        report = {key: value for key, value in asdict(record).items() if value not in (None, ())}
        if record.slot - 1 >= (self.result.first_slot or 0) and self.packets is not None:
            report["packets_previous_slot"] = self.packets.packets_in_slot(record.slot - 1)
        self.reporting.slot(report)
        self.note(asdict(record))

    def note(self, line: dict[str, Any]) -> None:
        """One line of the slot log (a slot's record, or a later fact about one, e.g. its packets)."""
        if self._file is not None:
            self._file.write(dumps_finite(line) + "\n")  # a NaN reading is written as null
            self._file.flush()
        for observer in self.observers:
            observer(line)
