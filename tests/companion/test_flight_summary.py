"""What a flight earned, computed on hand-made slot records and packet counts."""

from __future__ import annotations

import pytest
from builders import away_slot, depleted_slot, no_state_slot, route_slot

from companion.flight.record import FlightResult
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

    def quarantined_count(self) -> int:
        return self.unstored + 2

    def unstored_count(self) -> int:
        return self.unstored

    unstored = 0


def test_realized_gain_counts_every_slot_away_as_zero_and_z_as_flown_is_away_minus_one() -> None:
    policy = SpeedPolicy(fixed_speed(TINY, 1), TINY)
    records = [route_slot(TINY, 10, g=0, energy=12, level=1), route_slot(TINY, 11, g=2, energy=10, level=0),
               depleted_slot(TINY, 12, g=3), away_slot(13),
               away_slot(14)]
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
        exact_figures(TINY.with_charging_time(2.0), policy.actions, "paper").gain)
    assert summary.setpoint_hz == 25.0 and summary.setpoint_max_gap_ms == 45.0


def test_battery_cycles_and_the_interval_from_the_complete_ones() -> None:
    policy = SpeedPolicy(fixed_speed(TINY, 1), TINY)
    records = [
        # Cycle 0: two slots decided, depleted at 12, back at 15 (3 slots away).
        route_slot(TINY, 10, g=0, energy=12, level=1), route_slot(TINY, 11, g=2, energy=10, level=0),
        depleted_slot(TINY, 12, g=3), away_slot(13),
        away_slot(14),
        # Cycle 1: a slot without a state among the route's, depleted at 18, back at 22.
        route_slot(TINY, 15, g=3, energy=12, level=1), no_state_slot(16),
        route_slot(TINY, 17, g=1, energy=9, level=1), depleted_slot(TINY, 18, g=3),
        *[away_slot(k) for k in (19, 20, 21)],
        # Cycle 2: stopped on the route, incomplete.
        route_slot(TINY, 22, g=3, energy=12, level=0),
    ]
    result = FlightResult("stopped:SIGINT", records, away_slots=[3, 4], charges=2, first_slot=10,
                          end_slot=23)
    summary = summarize(TINY, policy, result, Packets({10: 4, 11: 1, 13: 7, 15: 2, 22: 3}))
    assert summary.cycles == [
        {"first_slot": 10, "route_slots": 2, "away_slots": 3, "reward": 8.0 + 5.5, "packets": 5,
         "complete": True},
        {"first_slot": 15, "route_slots": 3, "away_slots": 4, "reward": 6.0 + 4.0, "packets": 2,
         "complete": True},
        {"first_slot": 22, "route_slots": 1, "away_slots": 0, "reward": 7.5, "packets": 3, "complete": False},
    ]
    assert summary.slots == 13 and summary.route_slots == 5
    assert summary.realized_gain == pytest.approx(31.0 / 13)
    # The interval from cycles 0 and 1: R = 23.5 / 12, residuals ±(13.5 − 5R), s = √2·|13.5 − 5R|,
    # se = s / (6 √2), t(1) = 12.706205.
    r = 23.5 / 12
    half = 12.706205 * abs(13.5 - 5 * r) / 6
    assert summary.realized_gain_ci95 == pytest.approx((r - half, r + half), abs=1e-5)
    assert summary.to_dict()["realized_gain_ci95"] == pytest.approx([r - half, r + half], abs=1e-5)


def test_a_flight_that_ends_away_leaves_its_last_cycle_incomplete() -> None:
    policy = SpeedPolicy(fixed_speed(TINY, 0), TINY)
    records = [route_slot(TINY, 0, g=0, energy=12, level=0), depleted_slot(TINY, 1, g=1),
               away_slot(2)]
    result = FlightResult("stopped:SIGTERM", records, away_slots=[], charges=0, first_slot=0, end_slot=3)
    summary = summarize(TINY, policy, result, Packets({0: 2}))
    assert summary.cycles == [{"first_slot": 0, "route_slots": 1, "away_slots": 2, "reward": 6.5,
                               "packets": 2, "complete": False}]
    assert summary.realized_gain_ci95 is None


def test_a_flight_that_lost_packets_is_not_done() -> None:
    policy = SpeedPolicy(fixed_speed(TINY, 1), TINY)
    records = [route_slot(TINY, 10, g=0, energy=12, level=1)]
    packets = Packets({10: 4})
    packets.unstored = 1
    assert summarize(TINY, policy, FlightResult("done", records, first_slot=10, end_slot=11),
                     Packets({10: 4})).outcome == "done"
    summary = summarize(TINY, policy, FlightResult("done", records, first_slot=10, end_slot=11), packets)
    assert summary.outcome == "packets_lost"
    assert (summary.packets_quarantined, summary.packets_unstored) == (3, 1)
    taken_over = FlightResult("pilot_takeover", records, first_slot=10, end_slot=11)
    taken = summarize(TINY, policy, taken_over, packets)
    assert taken.outcome == "pilot_takeover"  # a takeover stays what it is; the count says the rest
