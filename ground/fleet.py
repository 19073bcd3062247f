"""The fleet as the ground sees it: each UAV's latest state, folded from the records it stored.

One owner for every figure the dashboard and `/api/summary` show. It is built from the database
(`Fleet.load`) and then kept current with each committed batch (`Fleet.apply`), so the live view and
the API count the same things the same way. Names are the companion's (its `FlightSummary`, its slot
records): `packets`, `slots`, `charges`, `realized_gain`, `expected_gain`, `energy`, `speed_level`.

realized_gain is the companion's: over the slots from its first decision to the latest reported,
Ω + w1·d − w2·m_a for each slot on the route (d: the packets the nodes sent in that slot, as stored
here), 0 for the depleted slot and every slot away, divided by the number of slots.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from ground.db.database import Database
from ground.messages import Event, Packet, Record, SlotReport, Status
from ground.plan import Plan
from policies.world.route import RouteGeometry

AWAY_PHASES = {"to_station", "landing", "taking_off", "to_route"}


@dataclass
class UavView:
    uav: str
    plan: Plan
    status: str | None = None
    mode: str | None = None
    state: str | None = None
    """"route", "away" (leaving, flying to or from the station) or "charging"."""
    outcome: str | None = None
    slot: int | None = None
    energy: int | None = None
    speed_level: int | None = None
    along_m: float | None = None
    position: tuple[float, float] | None = None
    packets: int = 0
    packets_by_cell: Counter[int] = field(default_factory=Counter)
    packets_by_slot: Counter[int] = field(default_factory=Counter)
    slots: int = 0
    charges: int = 0
    expected_gain_as_flown: float | None = None
    updated_at: float | None = None
    _route_levels: dict[int, int] = field(default_factory=dict)
    _first_route_slot: int | None = None
    _last_slot: int | None = None
    _geometry: RouteGeometry | None = None

    @property
    def geometry(self) -> RouteGeometry:
        if self._geometry is None or self._geometry.corners != self.plan.route_ned:
            self._geometry = RouteGeometry(self.plan.route_ned)
        return self._geometry

    @property
    def realized_gain(self) -> float | None:
        if self._first_route_slot is None or self._last_slot is None:
            return None
        slots = self._last_slot + 1 - self._first_route_slot
        p = self.plan
        reward = 0.0
        for k, level in self._route_levels.items():
            cost = p.energy_cost[level] if 0 <= level < len(p.energy_cost) else math.nan
            reward += p.omega + p.w1 * self.packets_by_slot[k] - p.w2 * cost
        gain = reward / slots if slots > 0 else None
        return gain if gain is None or math.isfinite(gain) else None

    def to_dict(self) -> dict[str, Any]:
        return {
            "uav": self.uav, "status": self.status, "mode": self.mode, "state": self.state,
            "outcome": self.outcome, "slot": self.slot, "energy": self.energy,
            "battery_units": self.plan.battery_units, "speed_level": self.speed_level,
            "position": list(self.position) if self.position is not None else None,
            "packets": self.packets,
            "packets_by_cell": {str(c): n for c, n in sorted(self.packets_by_cell.items())},
            "slots": self.slots, "charges": self.charges, "realized_gain": _rounded(self.realized_gain),
            "expected_gain": _rounded(self.plan.expected_gain),
            "expected_gain_as_flown": _rounded(self.expected_gain_as_flown),
            "scenario": self.plan.scenario, "updated_at": self.updated_at,
        }


class Fleet:
    def __init__(self, default_plan: Plan) -> None:
        self.default_plan = default_plan
        self.uavs: dict[str, UavView] = {}
        self.duplicates = 0
        self.quarantined = 0

    def view(self, uav: str) -> UavView:
        if uav not in self.uavs:
            self.uavs[uav] = UavView(uav, self.default_plan)
        return self.uavs[uav]

    @property
    def packets_total(self) -> int:
        return sum(v.packets for v in self.uavs.values())

    # --- folding records in ------------------------------------------------------------------------

    def apply(self, records: Iterable[Record]) -> None:
        """Fold newly stored records in (never duplicates: the database said which were new)."""
        for record in records:
            if isinstance(record, Packet):
                self.count_packets(record.uav, record.cell, record.slot, 1)
            elif isinstance(record, SlotReport):
                self._slot(record)
            elif isinstance(record, Event):
                self._event(record)
            elif isinstance(record, Status):
                view = self.view(record.uav)
                view.status = record.state
                view.updated_at = record.ts

    def count_packets(self, uav: str, cell: int, slot: int, n: int) -> None:
        view = self.view(uav)
        view.packets += n
        view.packets_by_cell[cell] += n
        view.packets_by_slot[slot] += n

    def _slot(self, report: SlotReport) -> None:
        view = self.view(report.uav)
        view.slots += 1
        view.slot = report.slot
        view.updated_at = report.ts
        view._last_slot = report.slot if view._last_slot is None else max(view._last_slot, report.slot)
        if report.kind == "route" and report.speed_level is not None:
            view._route_levels[report.slot] = report.speed_level
            if view._first_route_slot is None or report.slot < view._first_route_slot:
                view._first_route_slot = report.slot
            view.state = "route"
        # A depleted or away slot does not set the state: the return-to-charge events do, as they
        # happen (the away slots are reported all at once, when the UAV is back on the route).
        view.speed_level = report.speed_level
        if report.energy is not None:
            view.energy = report.energy
        if report.along_m is not None:
            view.along_m = report.along_m
            view.position = view.geometry.point_at(report.along_m)

    def _event(self, event: Event) -> None:
        view = self.view(event.uav)
        view.updated_at = event.ts
        if event.kind == "plan":
            plan = Plan.from_event(event.payload)
            if plan is not None:
                view.plan = plan
            return
        fields = _fields(event.payload)
        if event.kind == "mode" and isinstance(fields.get("to"), str):
            view.mode = fields["to"]
        elif event.kind == "return_to_charge":
            if event.phase == "charging":
                view.state = "charging"
                view.position = view.plan.station_ned
                view.speed_level = None
            elif event.phase in AWAY_PHASES:
                view.state = "away"
                view.speed_level = None
            elif event.phase == "resumed":
                view.charges += 1
                view.state = "route"
        elif event.kind == "summary":  # the companion's own summary once the flight is over
            gain = fields.get("expected_gain_as_flown")
            if isinstance(gain, int | float) and math.isfinite(gain):
                view.expected_gain_as_flown = float(gain)
        elif event.kind == "flight_end":
            view.outcome = str(fields.get("outcome"))[:64]
            charges = fields.get("charges")
            if isinstance(charges, int) and not isinstance(charges, bool) and charges >= view.charges:
                view.charges = charges
            gain = fields.get("expected_gain_as_flown")
            if isinstance(gain, int | float) and math.isfinite(gain):
                view.expected_gain_as_flown = float(gain)

    # --- views -------------------------------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """Everything the dashboard draws, as JSON."""
        uavs = {uav: view.to_dict() for uav, view in sorted(self.uavs.items())}
        return {
            "uavs": uavs,
            "routes": {uav: {"route_ned": view.plan.route_ned, "station_ned": view.plan.station_ned,
                             "speeds_mps": view.plan.speeds_mps} for uav, view in sorted(self.uavs.items())},
            "fleet": {
                "uavs": len(self.uavs),
                "online": sum(v.status == "online" for v in self.uavs.values()),
                "packets_total": self.packets_total,
                "slots_total": sum(v.slots for v in self.uavs.values()),
                "charges_total": sum(v.charges for v in self.uavs.values()),
                "duplicates": self.duplicates,
                "quarantined": self.quarantined,
            },
        }

    def summary(self) -> dict[str, Any]:
        """`GET /api/summary`: per UAV the packets, slots, charges, status and realized gain; the total."""
        return {
            "uavs": {uav: {"packets": v.packets, "slots": v.slots, "charges": v.charges, "status": v.status,
                           "realized_gain": _rounded(v.realized_gain),
                           "expected_gain": _rounded(v.plan.expected_gain)}
                     for uav, v in sorted(self.uavs.items())},
            "packets_total": self.packets_total,
        }

    @classmethod
    def load(cls, database: Database, default_plan: Plan) -> Fleet:
        """The fleet as the database holds it (every UAV, every stored record)."""
        fleet = cls(default_plan)
        # Plans and everything else in the order they arrived, so a plan applies to what follows.
        events = [Event(uav, ts, kind, phase, payload) for uav, ts, kind, phase, payload in database.query(
            "SELECT uav, ts, kind, phase, payload FROM uav_event ORDER BY id")]
        slots = [SlotReport(*row) for row in database.query(
            "SELECT uav, ts, slot, kind, speed_level, energy, cell, along_m, payload"
            " FROM slot_report ORDER BY id")]
        for event in events:
            if event.kind == "plan":
                fleet.apply([event])
        reports: list[SlotReport | Event] = [*slots, *(e for e in events if e.kind != "plan")]
        reports.sort(key=_report_ts)
        fleet.apply(reports)
        for uav, state, ts in database.query("SELECT uav, state, ts FROM uav_status ORDER BY id"):
            fleet.apply([Status(uav, state, ts)])
        for uav, cell, slot, n in database.query(
                "SELECT uav, cell, slot, COUNT(*) FROM packet GROUP BY uav, cell, slot"):
            fleet.count_packets(uav, int(cell), int(slot), int(n))
        fleet.quarantined = int(database.query("SELECT COUNT(*) FROM quarantine")[0][0])
        return fleet


def _report_ts(report: SlotReport | Event) -> float:
    return report.ts


def _fields(payload: str) -> dict[str, Any]:
    try:
        document = json.loads(payload)
    except json.JSONDecodeError:
        return {}
    return document if isinstance(document, dict) else {}


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(value, 4)
