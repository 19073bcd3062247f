"""What a flight earned, next to what the policy should have earned (SPEC.md, "From the air").

The realized gain is the reward per slot as flown (`companion.report.cycles`: Ω + w1·d − w2·m_a in
each slot decided on the route, d counted by the IoT collector, 0 in the depleted slot and every
slot away) over all slots from the first decision to the end, with a 95 % interval from the
complete battery cycles (`policies.study.renewal_reward`: the renewal-reward ratio, delta method).
Beside it the prediction: `expected_gain`, the policy's exact gain in the world it is flown in, and
`expected_gain_paper`, the paper's abstract world's. The model's z stands for the whole time away in
the paper's world; `expected_gain_as_flown` recomputes that world's gain with the measured time away
in place of z (a charge there takes 1 + z slots, so z as flown = mean slots away per charge − 1, at
least 1).
"""

from __future__ import annotations

import statistics
from dataclasses import asdict, dataclass
from typing import Any

from companion.flight.record import FlightResult, PacketCounting
from companion.flight.speed_policy import SpeedPolicy
from companion.report.cycles import battery_cycles, flight_span
from policies.exact.evaluation import exact_figures
from policies.study.renewal_reward import renewal_reward_gain
from policies.world.model import FLIGHT, PAPER
from policies.world.scenario import Scenario


@dataclass(frozen=True)
class FlightSummary:
    slots: int
    route_slots: int
    charges: int
    packets_stored: int
    packets_in_route_slots: int
    packets_quarantined: int
    """Payloads refused (not of the contract, not of this world, not authentic, or not storable)."""
    packets_unstored: int
    """Of those, packets of this world the store could not take: lost. A flight with any is not done."""
    realized_gain: float
    realized_gain_ci95: tuple[float, float] | None
    """From the complete battery cycles; None with fewer than two."""
    expected_gain: float
    expected_gain_paper: float
    away_slots_mean: float | None
    z_as_flown: float | None
    expected_gain_as_flown: float | None
    setpoint_hz: float
    setpoint_autopilot_hz: float
    setpoint_max_gap_ms: float
    setpoint_jitter_ms: float
    outcome: str
    cycles: list[dict[str, Any]]
    """Each battery cycle: first_slot, route_slots, away_slots, reward, packets, complete."""

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if self.realized_gain_ci95 is not None:
            d["realized_gain_ci95"] = list(self.realized_gain_ci95)
        return d


PACKETS_LOST = "packets_lost"
"""The outcome of a flight that went to plan but lost packets (the store refused some): not `done`."""


def flight_plan(scenario: Scenario, policy: SpeedPolicy) -> dict[str, Any]:
    """The flight's world and promise, as the `plan` event tells a ground station: the route and the
    station it draws, the battery and reward it counts the realized gain with, the expected gain."""
    return {"scenario": scenario.name, "battery_units": scenario.E, "omega": scenario.reward.omega,
            "w1": scenario.reward.w1, "w2": scenario.reward.w2, "energy_cost": list(scenario.uav.energy_cost),
            "speeds_mps": list(scenario.uav.speeds_mps),
            "route_ned": [list(corner) for corner in scenario.flight.route_ned],
            "station_ned": list(scenario.flight.station_ned),
            "expected_gain": exact_figures(scenario, policy.actions).gain}


def summarize(scenario: Scenario, policy: SpeedPolicy, result: FlightResult,
              packets: PacketCounting | None) -> FlightSummary:
    cycles = battery_cycles(scenario, result, packets)
    first, end = flight_span(result)
    slots = end - first
    reward = sum(c.cycle.reward for c in cycles)
    estimate = renewal_reward_gain([c.cycle for c in cycles if c.complete])
    route_slots = sum(1 for r in result.records if r.kind == "route" and r.speed_level is not None
                      and first <= r.slot < end)
    away_mean = statistics.fmean(result.away_slots) if result.away_slots else None
    z_flown = max(away_mean - 1.0, 1.0) if away_mean is not None else None
    as_flown = (exact_figures(scenario.with_charging_time(z_flown), policy.actions, PAPER).gain
                if z_flown is not None else None)
    stream = result.stream
    quarantined = packets.quarantined_count() if packets is not None else 0
    unstored = packets.unstored_count() if packets is not None else 0
    return FlightSummary(
        slots=slots,
        route_slots=route_slots,
        charges=result.charges,
        packets_stored=packets.stored_count() if packets is not None else 0,
        packets_in_route_slots=sum(c.cycle.packets for c in cycles),
        packets_quarantined=quarantined,
        packets_unstored=unstored,
        realized_gain=reward / slots if slots else 0.0,
        realized_gain_ci95=estimate.ci95,
        expected_gain=exact_figures(scenario, policy.actions, FLIGHT).gain,
        expected_gain_paper=exact_figures(scenario, policy.actions, PAPER).gain,
        away_slots_mean=away_mean,
        z_as_flown=z_flown,
        expected_gain_as_flown=as_flown,
        setpoint_hz=stream.wall_hz if stream else 0.0,
        setpoint_autopilot_hz=stream.autopilot_hz if stream else 0.0,
        setpoint_max_gap_ms=stream.max_gap_ms if stream else 0.0,
        setpoint_jitter_ms=stream.jitter_ms if stream else 0.0,
        outcome=PACKETS_LOST if result.outcome == "done" and unstored else result.outcome,
        cycles=[c.to_dict() for c in cycles],
    )


def table(summary: FlightSummary) -> str:
    """The summary as an aligned two-column table for a terminal, then one line per battery cycle."""
    rows = []
    for key, value in summary.to_dict().items():
        if key == "cycles":
            continue
        if isinstance(value, float):
            text = f"{value:.4f}"
        elif isinstance(value, list):
            text = "[" + ", ".join(f"{v:.4f}" for v in value) + "]"
        else:
            text = "-" if value is None else str(value)
        rows.append((key, text))
    width = max(len(k) for k, _ in rows)
    lines = [f"{k:<{width}}  {v}" for k, v in rows]
    lines.append("cycle  first_slot  route_slots  away_slots  reward  packets  complete")
    for i, c in enumerate(summary.cycles):
        lines.append(f"{i:>5}  {c['first_slot']:>10}  {c['route_slots']:>11}  {c['away_slots']:>10}  "
                     f"{c['reward']:>6.1f}  {c['packets']:>7}  {'yes' if c['complete'] else 'no'}")
    return "\n".join(lines)
