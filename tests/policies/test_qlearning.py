"""Tabular Q-learning: the discounted optimum on `tiny`, reproducibly; restarts reach the start chain."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from policies.exact.evaluation import exact_figures
from policies.exact.solver import solve_discounted
from policies.learn.hyperparameters import field_docs
from policies.learn.qlearning import QLearningConfig, _update, epsilon_at, restart_phases, train
from policies.study.generated import six_cell
from policies.world.model import PAPER, Model

# A per-pair schedule meeting the paper's conditions (Σβ = ∞, Σβ² < ∞): it lets the estimates
# settle closer than a constant β = 0.1 can, on a world whose actions differ by 0.05 in places.
CONVERGING = QLearningConfig(lr=0.5, lr_schedule="visits", lr_visits=10.0, envs=256)


def test_reaches_the_discounted_optimum_on_tiny(tiny):
    model = Model(tiny, PAPER)
    optimum = solve_discounted(model)
    best = exact_figures(tiny, optimum.policy, PAPER)
    result = train(tiny, 2_000_000, seed=0, config=CONVERGING, progress=False, world=PAPER)
    learnt = exact_figures(tiny, result.policy, PAPER)
    assert learnt.value_start == pytest.approx(best.value_start, abs=0.01)  # 59.38
    assert learnt.gain == pytest.approx(best.gain, rel=1e-3)
    # The learnt action values are close to Q* where the greedy policy flies.
    q_star = model.flying_reward[:, None, :] + tiny.gamma * optimum.values[model.flying_next]
    on_policy = np.take_along_axis(result.q, result.policy[:, :, None], axis=2)[:, 1:, 0]
    want = np.take_along_axis(q_star, result.policy[:, :, None], axis=2)[:, 1:, 0]
    assert np.abs(on_policy - want).mean() < 0.2  # values are ≈ 55


def test_same_seed_same_table(tiny):
    config = QLearningConfig(envs=32)
    a = train(tiny, 20_000, seed=3, config=config, progress=False, world=PAPER)
    b = train(tiny, 20_000, seed=3, config=config, progress=False, world=PAPER)
    c = train(tiny, 20_000, seed=4, config=config, progress=False, world=PAPER)
    assert np.array_equal(a.q, b.q)
    assert not np.array_equal(a.q, c.q)


def test_paper_defaults_and_a_learning_curve(tiny):
    config = QLearningConfig()
    assert (config.lr, config.lr_schedule, config.epsilon_start, config.epsilon_end) == (
        0.1,
        "constant",
        1.0,
        0.01,
    )
    result = train(tiny, 50_000, seed=1, config=config, progress=False, world=PAPER)
    assert result.steps >= 50_000
    assert len(result.curve) >= 10
    assert [p.steps for p in result.curve] == sorted(p.steps for p in result.curve)
    assert result.curve[-1].figures == exact_figures(tiny, result.policy, PAPER)


def test_epsilon_falls_linearly_from_one_to_a_hundredth():
    config = QLearningConfig(epsilon_decay=0.5)
    assert epsilon_at(config, 0, 1000) == 1.0
    assert epsilon_at(config, 250, 1000) == pytest.approx(0.505)
    assert epsilon_at(config, 500, 1000) == pytest.approx(0.01)
    assert epsilon_at(config, 999, 1000) == pytest.approx(0.01)


def test_every_hyperparameter_has_a_one_line_docstring():
    docs = field_docs(QLearningConfig)
    for f in dataclasses.fields(QLearningConfig):
        assert docs.get(f.name), f.name


def test_gamma_defaults_to_the_scenarios(tiny):
    # With γ = 0 the learnt values are one slot's expected reward; with the scenario's they are larger.
    myopic = train(tiny, 30_000, seed=0, config=QLearningConfig(gamma=0.0), progress=False, world=PAPER)
    assert myopic.q[:, 1:].max() < 10.0
    farsighted = train(tiny, 30_000, seed=0, progress=False, world=PAPER)
    assert farsighted.q[:, 1:].max() > 20.0


# The held-out world of issue 14: speed costs equal the locations advanced, so g + e is fixed within a
# battery and the 60 chains of decision states hold the start state (0, E) in one of them only.
SIX_CELL = six_cell(0)


def start_chain_share(scenario, visits):
    """Share of the decision-state updates that fell on the chain of (0, E): g + e ≡ E (mod G)."""
    g = np.arange(scenario.G)[:, None]
    e = np.arange(scenario.E + 1)[None, :]
    chain = ((g + e) % scenario.G == scenario.E % scenario.G) & (e >= 1)
    per_state = visits.sum(axis=2)
    return per_state[chain].sum() / per_state[:, 1:].sum()


def value_fraction(scenario, policy):
    best = exact_figures(scenario, solve_discounted(Model(scenario, PAPER)).policy, PAPER).value_start
    return exact_figures(scenario, policy, PAPER).value_start / best


def test_restarts_fly_the_start_chain_that_the_continuing_task_leaves():
    with_restarts = train(SIX_CELL, 500_000, seed=0, progress=False, world=PAPER)
    without = train(SIX_CELL, 500_000, seed=0, config=QLearningConfig(restart_every=0), progress=False,
                    world=PAPER)
    # Without restarts the start chain gets little more than its 1/60 after the first battery.
    rare = start_chain_share(SIX_CELL, without.visits)
    assert rare < 0.07
    assert start_chain_share(SIX_CELL, with_restarts.visits) > 2.5 * rare
    assert value_fraction(SIX_CELL, with_restarts.policy) > value_fraction(SIX_CELL, without.policy) + 0.01


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_six_cell_reaches_95_percent_of_the_optimal_start_value_in_a_million_steps(seed):
    result = train(SIX_CELL, 1_000_000, seed=seed, progress=False, world=PAPER)
    assert value_fraction(SIX_CELL, result.policy) >= 0.95  # 0.930 before restarts and q_init


def test_duplicates_in_a_batch_count_as_successive_updates():
    q = np.zeros(3)
    visits = np.zeros(3, dtype=np.int64)
    config = QLearningConfig(lr=0.1)
    # Pair 1 flown by four environments at once, pair 2 by one, both towards a target of 10.
    _update(q, visits, np.array([1, 1, 1, 1, 2]), np.full(5, 10.0), config)
    assert q[1] == pytest.approx(10 * (1 - 0.9**4))  # four β-steps, not one
    assert q[2] == pytest.approx(1.0)
    assert q[0] == 0.0
    assert visits.tolist() == [0, 4, 1]


def test_restarts_are_staggered_evenly_across_the_batch():
    phases = restart_phases(256, 1000)
    assert phases.min() == 0 and phases.max() < 1000
    # In any slot t, the environments restarting are those with (t + phase) % 1000 == 0: at most one.
    counts = np.bincount(phases, minlength=1000)
    assert counts.max() == 1 and counts.sum() == 256
    assert np.array_equal(restart_phases(4, 0), np.zeros(4))
    assert len(set(restart_phases(2000, 1000).tolist())) == 1000  # two per slot when envs > interval
