"""Tabular Q-learning: reaches the discounted optimum on `tiny`, reproducibly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from policies.exact.evaluation import exact_figures
from policies.exact.solver import solve_discounted
from policies.learn.hyperparameters import field_docs
from policies.learn.qlearning import QLearningConfig, epsilon_at, train
from policies.world.model import Model

# A per-pair schedule meeting the paper's conditions (Σβ = ∞, Σβ² < ∞): it lets the estimates
# settle closer than a constant β = 0.1 can, on a world whose actions differ by 0.05 in places.
CONVERGING = QLearningConfig(lr=0.5, lr_schedule="visits", lr_visits=10.0, envs=256)


def test_reaches_the_discounted_optimum_on_tiny(tiny):
    model = Model(tiny)
    optimum = solve_discounted(model)
    best = exact_figures(tiny, optimum.policy)
    result = train(tiny, 2_000_000, seed=0, config=CONVERGING, progress=False)
    learnt = exact_figures(tiny, result.policy)
    assert learnt.value_start == pytest.approx(best.value_start, abs=0.01)  # 59.38
    assert learnt.gain == pytest.approx(best.gain, rel=1e-3)
    # The learnt action values are close to Q* where the greedy policy flies.
    q_star = model.flying_reward[:, None, :] + tiny.gamma * optimum.values[model.flying_next]
    on_policy = np.take_along_axis(result.q, result.policy[:, :, None], axis=2)[:, 1:, 0]
    want = np.take_along_axis(q_star, result.policy[:, :, None], axis=2)[:, 1:, 0]
    assert np.abs(on_policy - want).mean() < 0.2  # values are ≈ 55


def test_same_seed_same_table(tiny):
    config = QLearningConfig(envs=32)
    a = train(tiny, 20_000, seed=3, config=config, progress=False)
    b = train(tiny, 20_000, seed=3, config=config, progress=False)
    c = train(tiny, 20_000, seed=4, config=config, progress=False)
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
    result = train(tiny, 50_000, seed=1, config=config, progress=False)
    assert result.steps >= 50_000
    assert len(result.curve) >= 10
    assert [p.steps for p in result.curve] == sorted(p.steps for p in result.curve)
    assert result.curve[-1].figures == exact_figures(tiny, result.policy)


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
    myopic = train(tiny, 30_000, seed=0, config=QLearningConfig(gamma=0.0), progress=False)
    assert myopic.q[:, 1:].max() < 10.0
    farsighted = train(tiny, 30_000, seed=0, progress=False)
    assert farsighted.q[:, 1:].max() > 20.0
