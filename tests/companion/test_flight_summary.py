"""What a flight earned, computed on hand-made slot records and packet counts."""

from __future__ import annotations

import pytest

from companion.flight.record import FlightResult, SlotRecord
from companion.flight.setpoint_stream import StreamFigures
from companion.flight.speed_policy import SpeedPolicy
from companion.report.summary import summarize
from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import exact_figures
from policies.world.scenario import load

TINY = load("tiny")  # Ω 5, w1 1, w2 0.5; costs 1, 2


class Packets:
    def __init__(self, per_slot: dict[int, int]) -> None:
        self.per_slot = per_slot

    def packets_in_slot(self, slot: int) -> int:
        return self.per_slot.get(slot, 0)

    def stored_count(self) -> int:
        return sum(self.per_slot.values()) + 3  # and three packets outside the flight's slots


def test_realized_gain_counts_every_slot_away_as_zero_and_z_as_flown_is_away_minus_one() -> None:
    policy = SpeedPolicy(fixed_speed(TINY, 1), TINY)
    records = [SlotRecord(10, 10.0, "route", 0, 0, 0, 12, 1), SlotRecord(11, 11.0, "route", 2, 0, 2, 10, 0),
               SlotRecord(12, 12.0, "depleted", 3, 0, 3, 0), SlotRecord(13, 13.0, "away"),
               SlotRecord(14, 14.0, "away")]
    result = FlightResult("done", records, away_slots=[3], charges=1, first_slot=10, end_slot=15,
                          stream=StreamFigures(100, 25.0, 25.0, 45.0, 1.0))
    summary = summarize(TINY, policy, result, Packets({10: 4, 11: 1, 13: 7}))
    # (5 + 4 − 0.5·2) + (5 + 1 − 0.5·1) over 5 slots; packets counted in slots away earn nothing.
    assert summary.realized_gain == pytest.approx((8.0 + 5.5) / 5)
    assert summary.slots == 5 and summary.route_slots == 2 and summary.charges == 1
    assert summary.packets_stored == 15
    assert summary.away_slots_mean == 3.0 and summary.z_as_flown == 2.0
    assert summary.expected_gain == pytest.approx(exact_figures(TINY, policy.actions).gain)
    assert summary.expected_gain_as_flown == pytest.approx(
        exact_figures(TINY.with_charging_time(2.0), policy.actions).gain)
    assert summary.setpoint_hz == 25.0 and summary.setpoint_max_gap_ms == 45.0
