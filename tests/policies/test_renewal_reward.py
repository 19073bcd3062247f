"""The renewal-reward gain and its interval, on hand-made cycles and by coverage."""

from __future__ import annotations

import math

import numpy as np
import pytest

from policies.study.renewal_reward import BatteryCycle, renewal_reward_gain, student_t_quantile


def cycles(*pairs: tuple[float, int]) -> list[BatteryCycle]:
    """(reward, slots) pairs as cycles with all slots on the route."""
    return [BatteryCycle(route_slots=t, away_slots=0, reward=y, packets=0) for y, t in pairs]


@pytest.mark.parametrize(("dof", "t"), [(1, 12.706205), (2, 4.302653), (3, 3.182446), (9, 2.262157),
                                        (29, 2.045230), (1000, 1.962339)])
def test_student_t_quantiles_match_the_tables(dof: int, t: float) -> None:
    assert student_t_quantile(0.975, dof) == pytest.approx(t, abs=2e-6)


def test_student_t_quantile_refuses_what_it_cannot_compute() -> None:
    with pytest.raises(ValueError, match=r"p = 0\.3"):
        student_t_quantile(0.3, 4)
    with pytest.raises(ValueError, match="dof = 0"):
        student_t_quantile(0.975, 0)


def test_gain_and_interval_on_hand_made_cycles() -> None:
    # Σ reward 300 over Σ slots 120: R = 2.5. Residuals Y − R·T: 0, −25, 15, 10; s² = 950 / 3;
    # se = s / (T̄ √n) = √(950/3) / (30 · 2) = 0.296586; t(3) = 3.182446: half-width 0.943870.
    estimate = renewal_reward_gain(cycles((100, 40), (50, 30), (90, 30), (60, 20)))
    assert estimate.gain == pytest.approx(2.5)
    assert estimate.cycles == 4
    assert estimate.ci95 is not None
    assert estimate.ci95[0] == pytest.approx(2.5 - 0.943870, abs=1e-5)
    assert estimate.ci95[1] == pytest.approx(2.5 + 0.943870, abs=1e-5)
    assert estimate.half_width_fraction == pytest.approx(0.943870 / 2.5, abs=1e-5)
    assert estimate.contains(3.4) and not estimate.contains(3.5)
    assert estimate.contains(3.45, widen_fraction=0.01)  # 3.4439 + 0.025


def test_equal_lengths_reduce_to_a_mean_and_its_t_interval() -> None:
    # Cycles of 10 slots earning 10, 20, 30: R = 2, s = 10, se = 10 / (10 √3), t(2) = 4.302653.
    estimate = renewal_reward_gain(cycles((10, 10), (20, 10), (30, 10)))
    assert estimate.gain == pytest.approx(2.0)
    assert estimate.half_width == pytest.approx(4.302653 / math.sqrt(3), abs=1e-5)


def test_cycles_at_one_rate_leave_no_doubt() -> None:
    estimate = renewal_reward_gain(cycles((30, 10), (60, 20), (12, 4)))
    assert estimate.gain == pytest.approx(3.0)
    assert estimate.ci95 == pytest.approx((3.0, 3.0))


def test_slots_away_count_in_the_denominator() -> None:
    flown = [BatteryCycle(route_slots=40, away_slots=40, reward=800.0, packets=300),
             BatteryCycle(route_slots=40, away_slots=60, reward=800.0, packets=300)]
    assert renewal_reward_gain(flown).gain == pytest.approx(1600 / 180)
    assert flown[1].slots == 100


def test_too_few_cycles_have_no_interval() -> None:
    assert renewal_reward_gain([]).ci95 is None and renewal_reward_gain([]).gain == 0.0
    one = renewal_reward_gain(cycles((50, 10)))
    assert one.gain == 5.0 and one.ci95 is None and one.half_width is None
    assert not one.contains(5.0)


def paper_like_flights(rng: np.random.Generator, flights: int,
                       n: int) -> tuple[list[list[BatteryCycle]], float]:
    """Flights of n cycles like paper's: 40 route slots earning Ω + Binomial(16, 0.3) each, 28 slots
    of transit and a geometric swap of mean 10 away; and the true gain E[Y] / E[T]."""
    route, transit, z, k, p, omega = 40, 28, 10.0, 16, 0.3, 12.0
    rewards = route * omega + rng.binomial(k * route, p, size=(flights, n))
    away = transit + rng.geometric(1.0 / z, size=(flights, n))
    flown = [[BatteryCycle(route, int(a), float(y), 0) for y, a in zip(ys, aways, strict=True)]
             for ys, aways in zip(rewards, away, strict=True)]
    return flown, route * (omega + k * p) / (route + transit + z)


@pytest.mark.parametrize(("n", "low", "high"), [(10, 0.88, 0.94), (100, 0.93, 0.96)])
def test_coverage_is_measured_not_assumed(n: int, low: float, high: float) -> None:
    """The delta method's interval covers the true gain 91 % of the time at 10 cycles (the geometric
    swap time is skewed: short cycles push R up), 94 % at 100: what docs/companion.md states."""
    flights, true_gain = paper_like_flights(np.random.default_rng(20261215), 3000, n)
    covered = sum(renewal_reward_gain(f).contains(true_gain) for f in flights) / len(flights)
    # 3000 flights: the measured coverage has a standard deviation of 0.5 %.
    assert low <= covered <= high
