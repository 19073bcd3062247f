"""A batch of environments of one scenario, stepped together with numpy.

Each environment is in a flying state `(g, e)` or charging `CH(g)`. A step draws the packets
`d ~ Binomial(K_c, p_c)` of every flying environment and the swap of every charging one from one
seeded generator, so a run is reproducible from its seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from policies.world.model import CHARGING_ENERGY, FloatArray, IntArray, Model
from policies.world.scenario import Scenario


@dataclass
class StepResult:
    reward: FloatArray
    """Reward of the slot, shape (n,)."""
    packets: IntArray
    """d: packets delivered in the slot (0 when not flying), shape (n,)."""
    energy_used: IntArray
    """m_a spent in the slot (0 when not flying), shape (n,)."""


class BatchSimulator:
    """`n` independent copies of the scenario's world, all starting at (0, E)."""

    def __init__(self, scenario: Scenario, n: int = 1, seed: int | None = 0) -> None:
        self.scenario = scenario
        self.model = Model(scenario)
        self.n = n
        self.rng = np.random.default_rng(seed)
        sc = scenario
        self._nodes = np.repeat(np.array(sc.iot.nodes_per_cell, dtype=np.int64), sc.L)
        self._p = np.repeat(np.array(sc.iot.p, dtype=float), sc.L)
        self.g = np.zeros(n, dtype=np.int64)
        self.e = np.full(n, sc.E, dtype=np.int64)
        self.is_charging = np.zeros(n, dtype=bool)

    def reset(self, which: NDArray[np.bool_] | None = None) -> None:
        """Put every environment (or those where `which` is true) back at the start state (0, E)."""
        at = slice(None) if which is None else np.asarray(which, dtype=bool)
        self.g[at] = 0
        self.e[at] = self.scenario.E
        self.is_charging[at] = False

    # -- what agents see ----------------------------------------------------------------------
    def observations(self) -> IntArray:
        """(c, l, e) of every environment, e = −1 while charging, shape (n, 3)."""
        L = self.scenario.L
        e = np.where(self.is_charging, CHARGING_ENERGY, self.e)
        return np.stack([self.g // L, self.g % L, e], axis=1)

    def state_indices(self) -> IntArray:
        """Tabular state index (see `policies.world.model`) of every environment, shape (n,)."""
        m = self.model
        return np.where(self.is_charging, m.n_flying + self.g, self.g * (m.E + 1) + self.e)

    def deciding(self) -> NDArray[np.bool_]:
        """Which environments are in a decision state (flying with e ≥ 1)."""
        return ~self.is_charging & (self.e >= 1)

    # -- dynamics -----------------------------------------------------------------------------
    def step(self, actions: IntArray) -> StepResult:
        """Fly one slot. `actions[i]` is the speed level of env i; ignored where it does not decide."""
        m, sc = self.model, self.scenario
        actions = np.asarray(actions, dtype=np.int64)
        flying = self.deciding()
        depleted = ~self.is_charging & (self.e == 0)
        charging = self.is_charging.copy()

        reward = np.zeros(self.n)
        packets = np.zeros(self.n, dtype=np.int64)
        energy_used = np.zeros(self.n, dtype=np.int64)

        if flying.any():
            a = actions[flying]
            g = self.g[flying]
            d = self.rng.binomial(self._nodes[g], self._p[g])
            cost = m.energy_cost[a]
            rw = sc.reward
            reward[flying] = rw.omega + rw.w1 * d - rw.w2 * cost
            packets[flying] = d
            energy_used[flying] = cost
            self.g[flying] = (g + m.advance[a]) % m.G
            self.e[flying] = np.maximum(self.e[flying] - cost, 0)

        # Depleted: this slot is spent leaving the route; next slot the UAV is charging.
        self.is_charging[depleted] = True
        if charging.any():
            swapped = charging & (self.rng.random(self.n) < m.swap_probability)
            self.is_charging[swapped] = False
            self.e[swapped] = sc.E
        return StepResult(reward, packets, energy_used)

    def step_policy(self, actions_table: IntArray) -> StepResult:
        """Fly one slot under a deterministic policy `actions_table[g, e]`."""
        return self.step(actions_table[self.g, self.e])
