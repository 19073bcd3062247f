"""The Gymnasium environment: Gymnasium's own checker, seeding, truncation, and the gain per step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import exact_figures
from policies.world.gym_env import ENV_ID, FastOrSlowEnv
from policies.world.model import PAPER


@pytest.mark.parametrize("name", ["tiny", "paper"])
def test_passes_gymnasiums_environment_checker(name):
    check_env(FastOrSlowEnv(name, world=PAPER), skip_render_check=True)


def test_registered_id_makes_the_environment():
    env = gym.make(ENV_ID, scenario="tiny")
    obs, info = env.reset(seed=3)
    assert obs.tolist() == [0, 0, 12]
    assert info["deciding"]


def test_same_seed_same_rewards():
    def rewards(seed):
        env = FastOrSlowEnv("tiny", world=PAPER)
        env.reset(seed=seed)
        return [env.step(1)[1] for _ in range(200)]

    assert rewards(5) == rewards(5)
    assert rewards(5) != rewards(6)


def test_continuing_task_truncated_after_max_slots():
    env = FastOrSlowEnv("tiny", max_episode_slots=50, world=PAPER)
    env.reset(seed=0)
    for slot in range(1, 51):
        _, _, terminated, truncated, _ = env.step(0)
        assert not terminated
        assert truncated == (slot == 50)


def test_charging_is_seen_as_minus_one_and_takes_no_decision():
    env = FastOrSlowEnv("tiny", world=PAPER)
    env.reset(seed=0)
    seen = []
    for _ in range(40):
        obs, reward, _, _, info = env.step(1)
        seen.append((int(obs[2]), info["deciding"], reward))
    assert any(e == -1 for e, _, _ in seen)
    # A step taken in a non-deciding slot earns nothing.
    assert all(r == 0.0 for _, deciding, r in seen if not deciding)


def test_average_reward_per_step_is_the_exact_gain(paper):
    env = FastOrSlowEnv(paper, max_episode_slots=10**9, world=PAPER)
    policy = fixed_speed(paper, 2)
    obs, _ = env.reset(seed=1)
    total, slots = 0.0, 60_000
    for _ in range(slots):
        cell, location, e = (int(x) for x in obs)
        action = policy[cell * paper.L + location, max(e, 0)]
        obs, reward, _, _, _ = env.step(action)
        total += float(reward)
    assert total / slots == pytest.approx(exact_figures(paper, policy, PAPER).gain, rel=0.01)


def test_refuses_an_action_that_is_not_a_speed_level():
    env = FastOrSlowEnv("tiny", world=PAPER)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not a speed level"):
        env.step(np.int64(5))
