"""What a flight earned, next to what the policy should have earned (SPEC.md, "From the air").

The realized gain is the reward per slot as flown: Ω + w1·d − w2·m_a in each slot on the route (d
counted by the IoT collector), 0 in the depleted slot and every slot away, over all slots from the
first decision to the end. The model's z stands for the whole time away; in the air that also holds
the transit, so the policy's exact gain is recomputed with the measured time away in place of z
(`expected_gain_as_flown`). A charge in the model takes 1 + z slots (the depleted slot, then CH(g)
for z slots on average), so z as flown = mean slots away per charge − 1 (at least 1).
"""

from __future__ import annotations

import statistics
from dataclasses import asdict, dataclass
from typing import Any

from companion.flight.record import FlightResult, PacketCounting
from companion.flight.speed_policy import SpeedPolicy
from policies.exact.evaluation import exact_figures
from policies.world.scenario import Scenario


@dataclass(frozen=True)
class FlightSummary:
    slots: int
    route_slots: int
    charges: int
    packets_stored: int
    packets_in_route_slots: int
    realized_gain: float
    expected_gain: float
    away_slots_mean: float | None
    z_as_flown: float | None
    expected_gain_as_flown: float | None
    setpoint_hz: float
    setpoint_autopilot_hz: float
    setpoint_max_gap_ms: float
    setpoint_jitter_ms: float
    outcome: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def summarize(scenario: Scenario, policy: SpeedPolicy, result: FlightResult,
              packets: PacketCounting | None) -> FlightSummary:
    r = scenario.reward
    reward = 0.0
    route_slots = 0
    packets_seen = 0
    for record in result.records:
        if record.kind != "route" or record.speed_level is None:
            continue
        d = packets.packets_in_slot(record.slot) if packets is not None else 0
        packets_seen += d
        reward += r.omega + r.w1 * d - r.w2 * scenario.uav.energy_cost[record.speed_level]
        route_slots += 1
    first = result.first_slot if result.first_slot is not None else 0
    end = result.end_slot
    if end is None:
        end = result.records[-1].slot + 1 if result.records else first
    slots = max(end - first, 0)
    expected = exact_figures(scenario, policy.actions).gain
    away_mean = statistics.fmean(result.away_slots) if result.away_slots else None
    z_flown = max(away_mean - 1.0, 1.0) if away_mean is not None else None
    as_flown = (exact_figures(scenario.with_charging_time(z_flown), policy.actions).gain
                if z_flown is not None else None)
    stream = result.stream
    return FlightSummary(
        slots=slots,
        route_slots=route_slots,
        charges=result.charges,
        packets_stored=packets.stored_count() if packets is not None else 0,
        packets_in_route_slots=packets_seen,
        realized_gain=reward / slots if slots else 0.0,
        expected_gain=expected,
        away_slots_mean=away_mean,
        z_as_flown=z_flown,
        expected_gain_as_flown=as_flown,
        setpoint_hz=stream.wall_hz if stream else 0.0,
        setpoint_autopilot_hz=stream.autopilot_hz if stream else 0.0,
        setpoint_max_gap_ms=stream.max_gap_ms if stream else 0.0,
        setpoint_jitter_ms=stream.jitter_ms if stream else 0.0,
        outcome=result.outcome,
    )


def table(summary: FlightSummary) -> str:
    """The summary as an aligned two-column table for a terminal."""
    rows = []
    for key, value in summary.to_dict().items():
        text = f"{value:.4f}" if isinstance(value, float) else ("-" if value is None else str(value))
        rows.append((key, text))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
