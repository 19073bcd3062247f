"""Exact evaluation (renewal-reward, closed-form discounted values) against independent computations."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import discounted_values, exact_figures, monte_carlo
from policies.exact.policy_check import PolicyError
from policies.world.model import PAPER, Model


def all_policies(model: Model) -> list[np.ndarray]:
    decisions = model.G * model.E
    out = []
    for choice in itertools.product(range(model.A), repeat=decisions):
        table = np.zeros((model.G, model.E + 1), dtype=np.int64)
        table[:, 1:] = np.array(choice).reshape(model.G, model.E)
        out.append(table)
    return out


def test_sanity_figures_of_spec(paper):
    # SPEC.md: paper, z = 10, fixed levels 0, 1, 2.
    gains = [exact_figures(paper, fixed_speed(paper, level), PAPER).gain for level in range(3)]
    assert gains == pytest.approx([15.5493, 14.0392, 12.7317], abs=5e-5)


def test_fixed_slowest_by_hand(paper):
    # Level 0: 2 units a slot, so 60 flying slots per battery, 1 location a slot. The return points
    # step by 60 mod 48 = 12: 0, 12, 24, 36, a cycle of 4 batteries = 240 slots = 5 rounds, so every
    # location is flown equally often and a flying slot collects the route's mean packets.
    f = exact_figures(paper, fixed_speed(paper, 0), PAPER)
    mean_packets = 16 * np.mean([0.1, 0.25, 0.6, 0.15])
    flying_fraction = 60 / (60 + 1 + 10)
    assert f.throughput == pytest.approx(mean_packets * flying_fraction)
    assert f.energy_per_slot == pytest.approx(2 * flying_fraction)
    assert f.gain == pytest.approx((15 + mean_packets - 1.0) * flying_fraction)


def test_discounted_values_match_a_dense_linear_solve(micro, dense):
    dense_chain, _ = dense
    model = Model(micro(), PAPER)
    rng = np.random.default_rng(3)
    for _ in range(20):
        policy = rng.integers(0, model.A, size=(model.G, model.E + 1))
        policy[:, 0] = 0
        P, r = dense_chain(model, policy)
        want = np.linalg.solve(np.eye(len(r)) - 0.8 * P, r)
        assert discounted_values(model, policy, 0.8) == pytest.approx(want, rel=1e-10, abs=1e-10)


def test_renewal_gain_matches_the_limit_distribution(micro, dense):
    _, dense_gain = dense
    model = Model(micro(), PAPER)
    for policy in all_policies(model)[::37]:
        f = exact_figures(model.scenario, policy, PAPER)
        assert f.gain == pytest.approx(dense_gain(model, policy), abs=1e-9)


def test_value_start_is_the_discounted_value_of_the_start_state(paper):
    model = Model(paper, PAPER)
    policy = fixed_speed(paper, 1)
    f = exact_figures(paper, policy, PAPER)
    assert f.value_start == pytest.approx(discounted_values(model, policy, paper.gamma)[model.start_state])


@pytest.mark.parametrize("level", [0, 2])
def test_monte_carlo_interval_covers_the_exact_gain(paper, level):
    policy = fixed_speed(paper, level)
    exact = exact_figures(paper, policy, PAPER)
    mc = monte_carlo(paper, policy, slots=4000, runs=100, seed=11, world=PAPER)
    assert mc.ci_low <= exact.gain <= mc.ci_high
    assert mc.ci_high - mc.ci_low < 0.2
    assert mc.throughput == pytest.approx(exact.throughput, rel=0.02)
    assert mc.energy_per_slot == pytest.approx(exact.energy_per_slot, rel=0.02)


def test_monte_carlo_is_reproducible_from_its_seed(tiny):
    policy = fixed_speed(tiny, 1)
    a = monte_carlo(tiny, policy, slots=200, runs=10, seed=5, world=PAPER)
    b = monte_carlo(tiny, policy, slots=200, runs=10, seed=5, world=PAPER)
    c = monte_carlo(tiny, policy, slots=200, runs=10, seed=6, world=PAPER)
    assert a == b
    assert a != c


def test_bad_policy_tables_are_refused(tiny):
    with pytest.raises(PolicyError, match=r"shape \(8, 12\).*\(8, 13\)"):
        exact_figures(tiny, np.zeros((8, 12), dtype=np.int64))
    bad = fixed_speed(tiny, 0)
    bad[3, 5] = 7
    with pytest.raises(PolicyError, match=r"actions\[3\]\[5\] = 7"):
        exact_figures(tiny, bad, PAPER)
    with pytest.raises(PolicyError, match="integer"):
        exact_figures(tiny, fixed_speed(tiny, 0).astype(float), PAPER)


def test_fixed_speed_refuses_a_missing_level(tiny):
    with pytest.raises(ValueError, match="speed level 2 does not exist"):
        fixed_speed(tiny, 2)
