"""A Gymnasium environment around the model, for other RL libraries (registered as `FastOrSlow-v0`).

One step is one slot, in the flight world unless `world="paper"`. The observation is the agent's
view `(c, l, e)` of SPEC.md, with `e = −1` while away; the action is a speed level. The task is
continuing: nothing ever
terminates, and an episode is truncated after `max_episode_slots` slots.

In the slots that take no decision (the slot spent leaving the route, and the time away)
the action is ignored and `info["deciding"]` is False. The long-run reward per step is then
exactly the gain of SPEC.md. `info` also carries the packets and energy of the slot, and the
tabular state index (`policies.world.model`).
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from policies.world.model import CHARGING_ENERGY, DEFAULT_WORLD, IntArray, World
from policies.world.scenario import Scenario, load
from policies.world.simulator import BatchSimulator

ENV_ID = "FastOrSlow-v0"


class FastOrSlowEnv(gym.Env[IntArray, np.int64]):
    """The UAV on its route: observation (c, l, e), action the speed level, reward of the slot."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (Gymnasium's class attribute)

    def __init__(self, scenario: Scenario | str = "paper", max_episode_slots: int = 10_000,
                 world: World = DEFAULT_WORLD) -> None:
        self.scenario = load(scenario) if isinstance(scenario, str) else scenario
        if max_episode_slots < 1:
            raise ValueError(f"max_episode_slots must be positive, got {max_episode_slots}")
        self.max_episode_slots = max_episode_slots
        sc = self.scenario
        self.observation_space = spaces.Box(
            low=np.array([0, 0, CHARGING_ENERGY], dtype=np.int64),
            high=np.array([sc.N - 1, sc.L - 1, sc.E], dtype=np.int64),
            dtype=np.int64,
        )
        self.action_space = spaces.Discrete(sc.A)
        self.world = world
        self._sim = BatchSimulator(sc, n=1, seed=None, world=world)
        self._slots = 0

    def _observation(self) -> IntArray:
        obs: IntArray = self._sim.observations()[0]
        return obs

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[IntArray, dict[str, Any]]:
        super().reset(seed=seed)
        # The simulator draws from the generator Gymnasium seeded, so `reset(seed=…)` reproduces.
        self._sim.rng = self.np_random
        self._sim.reset()
        self._slots = 0
        return self._observation(), {"deciding": True, "state": int(self._sim.state_indices()[0])}

    def step(self, action: np.int64 | int) -> tuple[IntArray, SupportsFloat, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(np.int64(action)):
            raise ValueError(f"action {action!r} is not a speed level 0..{self.scenario.A - 1}")
        deciding = bool(self._sim.deciding()[0])
        result = self._sim.step(np.array([int(action)], dtype=np.int64))
        self._slots += 1
        info = {
            "deciding": deciding,
            "packets": int(result.packets[0]),
            "energy_used": int(result.energy_used[0]),
            "state": int(self._sim.state_indices()[0]),
        }
        truncated = self._slots >= self.max_episode_slots
        return self._observation(), float(result.reward[0]), False, truncated, info


def register() -> None:
    """Register `FastOrSlow-v0` (scenario `paper` unless `gym.make(..., scenario=...)` says otherwise)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="policies.world.gym_env:FastOrSlowEnv",
                     kwargs={"scenario": "paper"})


register()
