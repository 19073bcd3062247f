"""The exact optima, against brute force, against each other and against the baselines."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import discounted_values, exact_figures
from policies.exact.solver import (
    evaluate_average,
    relative_value_iteration,
    solve_average,
    solve_discounted,
    value_iteration,
)
from policies.world.model import PAPER, Model


def every_policy(model: Model):
    for choice in itertools.product(range(model.A), repeat=model.G * model.E):
        table = np.zeros((model.G, model.E + 1), dtype=np.int64)
        table[:, 1:] = np.array(choice).reshape(model.G, model.E)
        yield table


@pytest.mark.parametrize("changes", [{}, {"charging__mean_slots": 6.0, "iot__p": [0.9, 0.0, 0.2]}])
def test_optima_match_brute_force_over_every_policy(micro, changes):
    model = Model(micro(**changes), PAPER)
    disc = solve_discounted(model)
    avg = solve_average(model)
    best_values = np.full(model.n_states, -np.inf)
    best_gain = -np.inf
    for policy in every_policy(model):  # 2^12 policies
        best_values = np.maximum(best_values, discounted_values(model, policy, model.scenario.gamma))
        best_gain = max(best_gain, exact_figures(model.scenario, policy, PAPER).gain)
    assert disc.values == pytest.approx(best_values, rel=1e-10)
    assert avg.gain == pytest.approx(best_gain, rel=1e-12)


@pytest.mark.parametrize("name", ["tiny", "paper"])
def test_discounted_optimum_is_its_policys_exact_value(name, request):
    scenario = request.getfixturevalue(name)
    model = Model(scenario, PAPER)
    sol = solve_discounted(model)
    assert sol.values == pytest.approx(discounted_values(model, sol.policy, scenario.gamma), rel=1e-12)
    start = exact_figures(scenario, sol.policy, PAPER).value_start
    assert start == pytest.approx(sol.values[model.start_state])


@pytest.mark.parametrize("name", ["tiny", "paper"])
def test_policy_iteration_and_value_iteration_agree(name, request):
    model = Model(request.getfixturevalue(name), PAPER)
    pi = solve_discounted(model)
    vi = value_iteration(model)
    assert vi.values == pytest.approx(pi.values, abs=1e-8)
    assert np.array_equal(vi.policy, pi.policy)


@pytest.mark.parametrize("name", ["tiny", "paper"])
def test_average_optimum_beats_every_fixed_speed_and_is_its_exact_gain(name, request):
    scenario = request.getfixturevalue(name)
    sol = solve_average(Model(scenario, PAPER))
    assert sol.gain == pytest.approx(exact_figures(scenario, sol.policy, PAPER).gain, rel=1e-12)
    for level in range(scenario.A):
        assert sol.gain >= exact_figures(scenario, fixed_speed(scenario, level), PAPER).gain
    # On paper it does strictly better than the best fixed speed (SPEC: 15.5493 at level 0).
    if name == "paper":
        assert sol.gain > 15.5493 + 0.1


def test_average_bias_solves_the_evaluation_equations(paper):
    model = Model(paper, PAPER)
    sol = solve_average(model)
    gains, h = evaluate_average(model, sol.policy)
    G, E = model.G, model.E
    g_idx, e_idx = np.meshgrid(np.arange(G), np.arange(1, E + 1), indexing="ij")
    a = sol.policy[g_idx, e_idx]
    s = g_idx * (E + 1) + e_idx
    nxt = model.flying_next[g_idx, e_idx, a]
    # h(s) + gain = r(s, a) + h(next) in every decision state ...
    assert h[s] + gains[s] == pytest.approx(model.flying_reward[g_idx, a] + h[nxt], abs=1e-8)
    # ... in the depleted slot, and while charging.
    depleted = np.arange(G) * (E + 1)
    charging = model.n_flying + np.arange(G)
    assert h[depleted] + gains[depleted] == pytest.approx(h[charging], abs=1e-8)
    q = model.swap_probability
    full = np.arange(G) * (E + 1) + E
    assert h[charging] + gains[charging] == pytest.approx(q * h[full] + (1 - q) * h[charging], abs=1e-8)


@pytest.mark.parametrize("name", ["micro", "tiny"])
def test_policy_iteration_and_relative_value_iteration_agree(name, request, micro):
    scenario = micro() if name == "micro" else request.getfixturevalue(name)
    model = Model(scenario, PAPER)
    pi = solve_average(model)
    rvi = relative_value_iteration(model)
    assert rvi.gain == pytest.approx(pi.gain, abs=1e-7)
    assert exact_figures(scenario, rvi.policy, PAPER).gain == pytest.approx(pi.gain, abs=1e-9)


def test_average_policy_iteration_from_the_slowest_policy_reaches_the_same_gain(paper):
    model = Model(paper, PAPER)
    warm = solve_average(model)
    cold = solve_average(model, initial=fixed_speed(paper, 0))
    assert cold.gain == pytest.approx(warm.gain, rel=1e-12)


@pytest.mark.parametrize("z", [10.0, 15.0, 20.0, 30.0, 50.0])
def test_discounted_optimum_flies_worse_than_always_slowest(paper, z):
    # SPEC.md: with γ = 0.9 the discounted optimum is not gain-optimal; for z ≥ 10 it even loses
    # to flying always at the slowest level.
    scenario = paper.with_charging_time(z)
    disc = solve_discounted(Model(scenario, PAPER))
    slowest = exact_figures(scenario, fixed_speed(scenario, 0), PAPER).gain
    assert exact_figures(scenario, disc.policy, PAPER).gain < slowest
