"""The exact MDP of SPEC.md, as arrays, in either world (docs/flight-world.md).

States are numbered so that every part of the project agrees:

- flying `(g, e)`, `0 ≤ g < G`, `0 ≤ e ≤ E`: index `g·(E+1) + e`;
- charging `CH(g)`: index `G·(E+1) + g`, remembering where the UAV left;
- (flight world only) the deterministic slots away on either side of the swap: for each `g`, the
  `out_slots[g] − 1` slots flying out after the one it leaves in, then the `back_slots[g]` slots
  from the swap to the route, numbered after the charging states, `g` by `g`.

A flying state either *decides* (the policy's speed level is flown, or, in the flight world, a
level the battery cannot afford sends the UAV away) or *leaves*: its slot is the first one away,
whatever the action. In the paper's world the deciding states are those with `e ≥ 1` and `(g, 0)`
is the depleted slot; in the flight world a state decides when at least one level is affordable:
`e − m_a ≥ reserve[g + k_a]` (docs/flight-world.md). The UAV comes back to `(g, return_energy[g])`
(`E` in the paper's world). The agents' view of a state is the triple `(c, l, e)`, with `e = −1`
while away.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray

from policies.world.scenario import Scenario

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

World = Literal["flight", "paper"]
"""`flight`: the world as flown (the default); `paper`: the paper's abstract world."""
WORLDS: tuple[World, ...] = get_args(World)
DEFAULT_WORLD: World = "flight"
PAPER: World = "paper"
FLIGHT: World = "flight"

CHARGING_ENERGY = -1
"""The energy an agent sees while the UAV is away charging."""


def check_world(world: str) -> World:
    if world not in WORLDS:
        raise ValueError(f"world {world!r}: expected one of {', '.join(WORLDS)}")
    return world


@dataclass(frozen=True)
class Model:
    """The tabular MDP of one scenario in one world: sizes, rewards, (nearly deterministic) transitions."""

    scenario: Scenario
    world: World = DEFAULT_WORLD

    def __post_init__(self) -> None:
        check_world(self.world)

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
        return self.n_flying + self.G + int(self.out_slots.sum() - self.G + self.back_slots.sum())

    def flying(self, g: int, e: int) -> int:
        return g * (self.E + 1) + e

    def charging(self, g: int) -> int:
        return self.n_flying + g

    @property
    def start_state(self) -> int:
        """(0, E): cell 0, location 0, full battery."""
        return self.flying(0, self.E)

    # -- the time away ----------------------------------------------------------------------------
    @cached_property
    def _away(self) -> tuple[IntArray, IntArray, IntArray, IntArray]:
        G, E = self.G, self.E
        if self.world == "paper":
            ones = np.ones(G, dtype=np.int64)
            zeros = np.zeros(G, dtype=np.int64)
            return ones, zeros, zeros, np.full(G, E, dtype=np.int64)
        from policies.world.flight import flight_away

        fa = flight_away(self.scenario)
        return fa.out_slots, fa.back_slots, fa.reserve, fa.return_energy

    @property
    def out_slots(self) -> IntArray:
        """Slots from the one the UAV leaves in to the last before the swap starts, by g (paper: 1)."""
        return self._away[0]

    @property
    def back_slots(self) -> IntArray:
        """Slots from the swap's end to the route, by g (paper: 0)."""
        return self._away[1]

    @property
    def reserve(self) -> IntArray:
        """Energy units that must be left to leave from g (paper: 0)."""
        return self._away[2]

    @property
    def return_energy(self) -> IntArray:
        """The energy the UAV resumes with at g (paper: E)."""
        return self._away[3]

    @cached_property
    def away_slots(self) -> FloatArray:
        """Expected slots away when leaving from g: out + z + back (paper: 1 + z)."""
        slots: FloatArray = (self.out_slots + self.back_slots).astype(float) + self.scenario.z
        return slots

    @cached_property
    def _chains(self) -> tuple[IntArray, IntArray]:
        """Index of the first out-chain state and of the first back-chain state of each g."""
        G = self.G
        n_out = self.out_slots - 1
        first_out = self.n_flying + G + np.concatenate([[0], np.cumsum(n_out)[:-1]]).astype(np.int64)
        first_back = self.n_flying + G + int(n_out.sum()) + np.concatenate(
            [[0], np.cumsum(self.back_slots)[:-1]]).astype(np.int64)
        return first_out, first_back

    @cached_property
    def leave_next(self) -> IntArray:
        """The state after the slot a UAV leaves g in: the next slot out, or CH(g), shape (G,)."""
        first_out, _ = self._chains
        ch = self.n_flying + np.arange(self.G)
        return np.where(self.out_slots > 1, first_out, ch).astype(np.int64)

    @cached_property
    def resume_state(self) -> IntArray:
        """Where the swap leads: the first slot back, or (g, return_energy[g]), shape (G,)."""
        _, first_back = self._chains
        home = np.arange(self.G) * (self.E + 1) + self.return_energy
        return np.where(self.back_slots > 0, first_back, home).astype(np.int64)

    @cached_property
    def return_state(self) -> IntArray:
        """The return point (g, return_energy[g]) of each g, shape (G,)."""
        return (np.arange(self.G) * (self.E + 1) + self.return_energy).astype(np.int64)

    @cached_property
    def chain(self) -> tuple[IntArray, IntArray, IntArray, IntArray]:
        """The deterministic away states: (index, next index, g, slots left until the return point
        not counting the swap), each of shape (n_chain,); out states come before CH(g), back after."""
        first_out, first_back = self._chains
        index, nxt, where, left = [], [], [], []
        for g in range(self.G):
            n_out, n_back = int(self.out_slots[g]) - 1, int(self.back_slots[g])
            for i in range(n_out):
                index.append(first_out[g] + i)
                nxt.append(first_out[g] + i + 1 if i + 1 < n_out else self.n_flying + g)
                where.append(g)
                left.append(n_out - i + n_back)
            for j in range(n_back):
                index.append(first_back[g] + j)
                nxt.append(first_back[g] + j + 1 if j + 1 < n_back else int(self.return_state[g]))
                where.append(g)
                left.append(n_back - j)
        as_array = [np.array(x, dtype=np.int64) for x in (index, nxt, where, left)]
        return as_array[0], as_array[1], as_array[2], as_array[3]

    @cached_property
    def chain_before_swap(self) -> NDArray[np.bool_]:
        """For each chain state (in `chain` order): does the swap still lie ahead?"""
        index, _, where, _ = self.chain
        return np.asarray(index < self._chains[1][where], dtype=bool) if len(index) else np.zeros(0, bool)

    # -- flying ---------------------------------------------------------------------------------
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
    def flown_level(self) -> IntArray:
        """The level flown from `g` when the policy says `a`, shape (G, A): in the flight world the
        fastest the corners ahead allow (`policies.world.corners`), in the paper's `a` itself."""
        if self.world == "paper":
            return np.broadcast_to(np.arange(self.A, dtype=np.int64), (self.G, self.A)).copy()
        from policies.world.corners import flown_levels

        return np.array(flown_levels(self.scenario), dtype=np.int64).reshape(self.G, self.A)

    @cached_property
    def flown_advance(self) -> IntArray:
        """Locations a slot from `g` at level `a` advances, k of the level flown, shape (G, A)."""
        out: IntArray = self.advance[self.flown_level]
        return out

    @cached_property
    def flown_cost(self) -> IntArray:
        """Energy units a slot from `g` at level `a` costs, m of the level flown, shape (G, A)."""
        out: IntArray = self.energy_cost[self.flown_level]
        return out

    @cached_property
    def flying_reward(self) -> FloatArray:
        """Expected reward Ω + w1·E[d] − w2·m of a slot flown from `g` at level `a`, shape (G, A)."""
        rw = self.scenario.reward
        cost: FloatArray = self.flown_cost.astype(float)
        reward: FloatArray = rw.omega + rw.w1 * self.mean_packets[:, None] - rw.w2 * cost
        return reward

    @cached_property
    def flies(self) -> NDArray[np.bool_]:
        """Whether the slot from (g, e) at level a is flown on the route (else it leaves), (G, E+1, A)."""
        G, E = self.G, self.E
        e = np.arange(E + 1)[None, :, None]
        if self.world == "paper":
            return np.broadcast_to(e >= 1, (G, E + 1, self.A)).copy()
        g_next = (np.arange(G)[:, None] + self.flown_advance) % G  # (G, A)
        need = self.reserve[g_next][:, None, :]
        return np.asarray(e - self.flown_cost[:, None, :] >= need, dtype=bool)

    @cached_property
    def deciding(self) -> NDArray[np.bool_]:
        """Decision states: flying states where some level is flown, shape (G, E+1)."""
        return np.asarray(self.flies.any(axis=2), dtype=bool)

    @cached_property
    def slot_reward(self) -> FloatArray:
        """Expected reward of the slot from (g, e) at level a (0 when it leaves), shape (G, E+1, A)."""
        r: FloatArray = np.where(self.flies, self.flying_reward[:, None, :], 0.0)
        return r

    @cached_property
    def flying_next(self) -> IntArray:
        """Next state of each flying state (g, e) under each action, shape (G, E+1, A).

        A slot flown goes to `((g + k) mod G, max(e − m, 0))` of the level flown; a slot that leaves
        to `leave_next[g]`.
        """
        G, E, A = self.G, self.E, self.A
        g = np.arange(G)[:, None, None]
        e = np.arange(E + 1)[None, :, None]
        g_next = (g + self.flown_advance[:, None, :]) % G
        e_next = np.maximum(e - self.flown_cost[:, None, :], 0)
        nxt = np.broadcast_to(g_next * (E + 1) + e_next, (G, E + 1, A))
        leave = np.broadcast_to(self.leave_next[:, None, None], (G, E + 1, A))
        return np.where(self.flies, nxt, leave).astype(np.int64)

    @property
    def swap_probability(self) -> float:
        """Probability 1/z that the battery swap finishes at the end of a charging slot."""
        return 1.0 / self.scenario.z

    def away_location(self, state: int) -> int:
        """g of an away state (the location the UAV left and comes back to)."""
        return int(self.state_location[state])

    @cached_property
    def state_location(self) -> IntArray:
        """g of every state (flying: its location; away: the location left), shape (n_states,)."""
        loc = np.empty(self.n_states, dtype=np.int64)
        loc[: self.n_flying] = np.repeat(np.arange(self.G), self.E + 1)
        loc[self.n_flying : self.n_flying + self.G] = np.arange(self.G)
        index, _, where, _ = self.chain
        loc[index] = where
        return loc

    def observation(self, state: int) -> tuple[int, int, int]:
        """The agent's view (c, l, e) of a state index; e = −1 while away."""
        L = self.scenario.L
        if state >= self.n_flying:
            g = self.away_location(state)
            return g // L, g % L, CHARGING_ENERGY
        g, e = divmod(state, self.E + 1)
        return g // L, g % L, e

    def decision_mask(self) -> NDArray[np.bool_]:
        """True for decision states, shape (n_states,)."""
        mask = np.zeros(self.n_states, dtype=bool)
        mask[: self.n_flying] = self.deciding.ravel()
        return mask
