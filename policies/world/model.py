"""The exact MDP of SPEC.md, as arrays.

States are numbered so that every part of the project agrees:

- flying `(g, e)`, `0 ≤ g < G`, `0 ≤ e ≤ E`: index `g·(E+1) + e` (`e = 0` is the depleted slot,
  spent leaving the route; the action there is ignored);
- charging `CH(g)`: index `G·(E+1) + g`, remembering where the UAV left.

A *decision state* is a flying state with `e ≥ 1`. The agents' view of a state is the triple
`(c, l, e)`, with `e = −1` while charging.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from policies.world.scenario import Scenario

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

CHARGING_ENERGY = -1
"""The energy an agent sees while the UAV is away charging."""


@dataclass(frozen=True)
class Model:
    """The tabular MDP of one scenario: sizes, rewards and the (nearly deterministic) transitions."""

    scenario: Scenario

    @property
    def G(self) -> int:
        return self.scenario.G

    @property
    def E(self) -> int:
        return self.scenario.E

    @property
    def A(self) -> int:
        return self.scenario.A

    @property
    def n_flying(self) -> int:
        return self.G * (self.E + 1)

    @property
    def n_states(self) -> int:
        return self.n_flying + self.G

    def flying(self, g: int, e: int) -> int:
        return g * (self.E + 1) + e

    def charging(self, g: int) -> int:
        return self.n_flying + g

    @property
    def start_state(self) -> int:
        """(0, E): cell 0, location 0, full battery."""
        return self.flying(0, self.E)

    @cached_property
    def mean_packets(self) -> FloatArray:
        """E[d] in a slot started at each global location: K_c · p_c of its cell, shape (G,)."""
        sc = self.scenario
        per_cell = np.array(sc.iot.nodes_per_cell, dtype=float) * np.array(sc.iot.p)
        return np.repeat(per_cell, sc.L)

    @cached_property
    def energy_cost(self) -> IntArray:
        return np.array(self.scenario.uav.energy_cost, dtype=np.int64)

    @cached_property
    def advance(self) -> IntArray:
        return np.array(self.scenario.advance, dtype=np.int64)

    @cached_property
    def flying_reward(self) -> FloatArray:
        """Expected reward Ω + w1·E[d] − w2·m_a of a slot flown from `g` at level `a`, shape (G, A)."""
        rw = self.scenario.reward
        return rw.omega + rw.w1 * self.mean_packets[:, None] - rw.w2 * self.energy_cost[None, :].astype(float)

    @cached_property
    def flying_next(self) -> IntArray:
        """Next flying state of each decision state (g, e ≥ 1) under each action, shape (G, E+1, A).

        Row `e = 0` holds the depleted state's successor `CH(g)` for every action.
        """
        G, E, A = self.G, self.E, self.A
        g = np.arange(G)[:, None, None]
        e = np.arange(E + 1)[None, :, None]
        g_next = (g + self.advance[None, None, :]) % G
        e_next = np.maximum(e - self.energy_cost[None, None, :], 0)
        nxt = g_next * (E + 1) + e_next
        nxt[:, 0, :] = self.n_flying + np.arange(G)[:, None]
        return np.broadcast_to(nxt, (G, E + 1, A)).copy()

    @property
    def swap_probability(self) -> float:
        """Probability 1/z that the battery swap finishes at the end of a charging slot."""
        return 1.0 / self.scenario.z

    def observation(self, state: int) -> tuple[int, int, int]:
        """The agent's view (c, l, e) of a state index; e = −1 while charging."""
        L = self.scenario.L
        if state >= self.n_flying:
            g = state - self.n_flying
            return g // L, g % L, CHARGING_ENERGY
        g, e = divmod(state, self.E + 1)
        return g // L, g % L, e

    def decision_mask(self) -> NDArray[np.bool_]:
        """True for decision states (flying with e ≥ 1), shape (n_states,)."""
        mask = np.zeros(self.n_states, dtype=bool)
        mask[: self.n_flying] = np.tile(np.arange(self.E + 1) >= 1, self.G)
        return mask
