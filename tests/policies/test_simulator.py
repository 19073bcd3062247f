"""The batched simulator against the exact model."""

from __future__ import annotations

import numpy as np
import pytest

from policies.exact.baselines import fixed_speed
from policies.world.model import PAPER, Model
from policies.world.simulator import BatchSimulator


def test_every_step_follows_the_models_transitions(tiny):
    model = Model(tiny, PAPER)
    sim = BatchSimulator(tiny, n=200, seed=4, world=PAPER)
    rng = np.random.default_rng(0)
    for _ in range(300):
        before = sim.state_indices()
        deciding = sim.deciding()
        actions = rng.integers(0, tiny.A, size=sim.n)
        sim.step(actions)
        after = sim.state_indices()
        g, e = np.divmod(before, model.E + 1)
        flying = before < model.n_flying
        want = model.flying_next[g[flying], e[flying], actions[flying]]
        assert np.array_equal(after[flying], want)
        # Charging CH(g) either stays or comes back full at (g, E).
        ch = ~flying
        gch = before[ch] - model.n_flying
        assert np.all((after[ch] == before[ch]) | (after[ch] == gch * (model.E + 1) + model.E))
        assert np.array_equal(deciding, flying & (e >= 1))


def test_packets_and_rewards_have_the_models_means(paper):
    model = Model(paper, PAPER)
    sim = BatchSimulator(paper, n=4000, seed=1, world=PAPER)
    # Spread the batch over the route first, then compare per-slot means to the model's.
    policy = fixed_speed(paper, 1)
    for _ in range(50):
        sim.step_policy(policy)
    deciding = sim.deciding()
    g = sim.g.copy()
    step = sim.step_policy(policy)
    want_reward = model.flying_reward[g[deciding], 1]
    assert np.mean(step.reward[deciding] - want_reward) == pytest.approx(0.0, abs=0.05)
    assert np.all(step.energy_used[deciding] == 3)
    assert np.all(step.reward[~deciding] == 0.0)


def test_charging_time_is_geometric_with_mean_z(paper):
    sim = BatchSimulator(paper, n=20_000, seed=2, world=PAPER)
    sim.e[:] = 0  # every UAV depletes now
    sim.step(np.zeros(sim.n, dtype=np.int64))
    assert sim.is_charging.all()
    away = np.zeros(sim.n)
    back = np.zeros(sim.n, dtype=bool)
    full = np.zeros(sim.n, dtype=bool)
    for _ in range(1000):  # P(a swap takes > 1000 slots) = 0.9^1000: never
        away += ~back
        sim.step(np.zeros(sim.n, dtype=np.int64))
        returning = ~back & ~sim.is_charging
        full[returning] = sim.e[returning] == paper.E
        back |= returning
        if back.all():
            break
    assert back.all() and full.all()
    assert away.min() >= 1
    assert away.mean() == pytest.approx(paper.z, rel=0.03)


def test_same_seed_same_flight(tiny):
    policy = fixed_speed(tiny, 0)
    runs = []
    for seed in (7, 7, 8):
        sim = BatchSimulator(tiny, n=16, seed=seed, world=PAPER)
        runs.append(np.array([sim.step_policy(policy).reward for _ in range(100)]))
    assert np.array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])



def test_swapping_is_the_geometric_part_of_the_time_away_in_the_flight_world(tiny):
    model = Model(tiny)  # the flight world: the slots flown out, the swap CH(g), the slots back
    sim = BatchSimulator(tiny, n=64, seed=5)
    policy = fixed_speed(tiny, 1)
    away, swap = np.zeros(sim.n, dtype=np.int64), np.zeros(sim.n, dtype=np.int64)
    periods = 0
    for _ in range(1500):
        swapping = sim.swapping()
        state = sim.state_indices()
        assert np.array_equal(swapping, (state >= model.n_flying) & (state < model.n_flying + model.G))
        was_away = sim.is_charging.copy()
        away += was_away
        swap += swapping
        sim.step_policy(policy)
        back = was_away & ~sim.is_charging
        g = sim.g[back]  # where it left is where it resumes
        # Away after the slot it leaves in: out_slots − 1 slots out, the swap, back_slots back.
        assert np.array_equal(away[back] - swap[back], model.out_slots[g] - 1 + model.back_slots[g])
        assert np.all(swap[back] >= 1)
        periods += int(back.sum())
        away[back] = 0
        swap[back] = 0
    assert periods > 50
