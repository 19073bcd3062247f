"""A flight cut into its battery cycles: what each slot earned, and each cycle's slots and reward.

A cycle runs from a start on the route (the first decision, or the slot the route resumes in after a
swap) to the next one: its slots on the route (decided, or without a state), then the depleted slot
and the slots away. A slot decided on the route earns Ω + w1·d − w2·m_a (d: packets stored whose
`slot` field is that slot); every other slot earns 0. A cycle is complete when its charge came back
to the route; a flight that ends on the route or away leaves its last cycle incomplete, and the
interval (policies.study.renewal_reward) uses complete cycles only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from companion.flight.record import FlightResult, PacketCounting, SlotRecord
from policies.study.renewal_reward import BatteryCycle
from policies.world.scenario import Scenario


@dataclass(frozen=True)
class FlownCycle:
    first_slot: int
    cycle: BatteryCycle
    complete: bool

    def to_dict(self) -> dict[str, Any]:
        c = self.cycle
        return {"first_slot": self.first_slot, "route_slots": c.route_slots, "away_slots": c.away_slots,
                "reward": round(c.reward, 6), "packets": c.packets, "complete": self.complete}


def slot_reward(scenario: Scenario, record: SlotRecord, packets: int) -> float:
    """What one slot earned: Ω + w1·d − w2·m_a when decided on the route, else 0."""
    if record.kind != "route" or record.speed_level is None:
        return 0.0
    r = scenario.reward
    return r.omega + r.w1 * packets - r.w2 * scenario.uav.energy_cost[record.speed_level]


def flight_span(result: FlightResult) -> tuple[int, int]:
    """(first slot, end slot) of the flight: from the first decision to the end (not flown)."""
    first = result.first_slot if result.first_slot is not None else 0
    end = result.end_slot
    if end is None:
        end = result.records[-1].slot + 1 if result.records else first
    return first, max(end, first)


def battery_cycles(scenario: Scenario, result: FlightResult,
                   packets: PacketCounting | None) -> list[FlownCycle]:
    first, end = flight_span(result)
    # Each finished charge: the depleted slot and the slot the route resumes in.
    depleted = [r.slot for r in result.records if r.kind == "depleted"]
    resumes = [slot + away for slot, away in zip(depleted, result.away_slots, strict=False)]
    starts = [first, *[s for s in resumes if s < end]]
    ends = [*starts[1:], end]
    cycles = []
    for i, (start, stop) in enumerate(zip(starts, ends, strict=True)):
        complete = i < len(resumes) and resumes[i] == stop
        left_at = next((s for s in depleted if start <= s < stop), None)
        away = stop - left_at if left_at is not None else 0
        reward, packets_flown = 0.0, 0
        for record in result.records:
            if start <= record.slot < stop and record.kind == "route" and record.speed_level is not None:
                d = packets.packets_in_slot(record.slot) if packets is not None else 0
                reward += slot_reward(scenario, record, d)
                packets_flown += d
        cycles.append(FlownCycle(start, BatteryCycle(stop - start - away, away, reward, packets_flown),
                                 complete))
    return cycles
