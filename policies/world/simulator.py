"""A batch of environments of one scenario, stepped together with numpy.

Each environment is in a flying state `(g, e)` or away (`CH(g)`, and in the flight world the
deterministic slots out and back around it). A step draws the packets `d ~ Binomial(K_c, p_c)` of
every slot flown on the route and the swap of every charging one from one seeded generator, so a
run is reproducible from its seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from policies.world.model import CHARGING_ENERGY, DEFAULT_WORLD, FloatArray, IntArray, Model, World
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
    """`n` independent copies of the scenario's world, all starting at (0, E).

    `g`, `e` and `is_charging` describe each UAV (away, `g` is the location it left and comes back
    to, and `is_charging` is True for the whole time away); the state index says the rest.
    """

    def __init__(self, scenario: Scenario, n: int = 1, seed: int | None = 0,
                 world: World = DEFAULT_WORLD) -> None:
        self.scenario = scenario
        self.model = Model(scenario, world)
        self.n = n
        self.rng = np.random.default_rng(seed)
        sc = scenario
        self._nodes = np.repeat(np.array(sc.iot.nodes_per_cell, dtype=np.int64), sc.L)
        self._p = np.repeat(np.array(sc.iot.p, dtype=float), sc.L)
        m = self.model
        # Where each deterministic away state leads.
        self._chain_next = np.zeros(m.n_states, dtype=np.int64)
        index, nxt, _, _ = m.chain
        self._chain_next[index] = nxt
        self.g = np.zeros(n, dtype=np.int64)
        self.e = np.full(n, sc.E, dtype=np.int64)
        self.is_charging = np.zeros(n, dtype=bool)
        self._away_state = np.zeros(n, dtype=np.int64)

    def reset(self, which: NDArray[np.bool_] | None = None) -> None:
        """Put every environment (or those where `which` is true) back at the start state (0, E)."""
        at = slice(None) if which is None else np.asarray(which, dtype=bool)
        self.g[at] = 0
        self.e[at] = self.scenario.E
        self.is_charging[at] = False

    # -- what agents see ----------------------------------------------------------------------
    def observations(self) -> IntArray:
        """(c, l, e) of every environment, e = −1 while away, shape (n, 3)."""
        L = self.scenario.L
        e = np.where(self.is_charging, CHARGING_ENERGY, self.e)
        return np.stack([self.g // L, self.g % L, e], axis=1)

    def state_indices(self) -> IntArray:
        """Tabular state index (see `policies.world.model`) of every environment, shape (n,)."""
        m = self.model
        return np.where(self.is_charging, self._away_state, self.g * (m.E + 1) + self.e)

    def swapping(self) -> NDArray[np.bool_]:
        """Which environments are at the station waiting for the swap (`CH(g)`): the geometric part
        of the time away, as against the deterministic slots flown out and back around it."""
        return self.is_charging & (self._away_state < self.model.n_flying + self.model.G)

    def deciding(self) -> NDArray[np.bool_]:
        """Which environments are in a decision state."""
        return ~self.is_charging & self.model.deciding[self.g, np.clip(self.e, 0, self.scenario.E)]

    # -- dynamics -----------------------------------------------------------------------------
    def step(self, actions: IntArray) -> StepResult:
        """Fly one slot. `actions[i]` is the speed level of env i; ignored where it does not decide."""
        m, sc = self.model, self.scenario
        actions = np.asarray(actions, dtype=np.int64)
        state = self.state_indices()
        on_route = ~self.is_charging
        charging = self.is_charging & (state < m.n_flying + m.G)
        chained = self.is_charging & ~charging

        reward = np.zeros(self.n)
        packets = np.zeros(self.n, dtype=np.int64)
        energy_used = np.zeros(self.n, dtype=np.int64)
        nxt = state.copy()

        if on_route.any():
            g, e = self.g[on_route], self.e[on_route]
            a = np.where(m.deciding[g, e], actions[on_route], 0)
            nxt[on_route] = m.flying_next[g, e, a]
            flown = np.zeros(self.n, dtype=bool)
            flown[on_route] = m.flies[g, e, a]
        else:
            flown = np.zeros(self.n, dtype=bool)
        if flown.any():
            a = actions[flown]
            g = self.g[flown]
            d = self.rng.binomial(self._nodes[g], self._p[g])
            cost = m.flown_cost[g, a]
            rw = sc.reward
            reward[flown] = rw.omega + rw.w1 * d - rw.w2 * cost
            packets[flown] = d
            energy_used[flown] = cost

        if charging.any():
            swapped = charging & (self.rng.random(self.n) < m.swap_probability)
            nxt[swapped] = m.resume_state[self.g[swapped]]
        if chained.any():
            nxt[chained] = self._chain_next[state[chained]]
        self._set(nxt)
        return StepResult(reward, packets, energy_used)

    def _set(self, state: IntArray) -> None:
        m = self.model
        away = state >= m.n_flying
        self.is_charging[:] = away
        self._away_state[:] = np.where(away, state, 0)
        flying = ~away
        self.g[flying], self.e[flying] = np.divmod(state[flying], m.E + 1)
        self.g[away] = m.state_location[state[away]]
        self.e[away] = 0

    def step_policy(self, actions_table: IntArray) -> StepResult:
        """Fly one slot under a deterministic policy `actions_table[g, e]`."""
        return self.step(actions_table[self.g, self.e])
