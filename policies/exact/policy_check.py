"""Under a deterministic policy, every flying state's flight to its next depletion, in closed form.

Positions and energy evolve deterministically under a deterministic policy; only the packets and
the charging time are random. So from a flying state `(g, e)` the UAV flies a fixed sequence of
slots down to one depleted state `(g*, 0)`, spends that slot leaving the route and then a
geometric charging time of mean `z`, and comes back at the *return point* `(g*, E)`. Each slot
spends at least one energy unit, so the flight from `(g, e)` only passes through states of lower
energy: one sweep over `e = 1..E`, vectorised over `g`, gives every state's flight (SPEC.md,
"Objectives and exact figures").

The return points form a functional graph `g → g*` on `G` nodes. Its cycles are the renewal
cycles of the renewal-reward theorem; the cycle reached from a return point fixes that point's
long-run gain. Pointer doubling on that graph keeps everything vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from policies.world.model import FloatArray, IntArray, Model


class PolicyError(ValueError):
    """A policy table has the wrong shape or holds an action that is not a speed level."""


def check_policy(model: Model, policy: NDArray[np.integer] | IntArray) -> IntArray:
    """The policy as an int64 table `actions[g, e]` of shape (G, E+1), or `PolicyError` saying why not."""
    actions = np.asarray(policy)
    want = (model.G, model.E + 1)
    if actions.shape != want:
        raise PolicyError(f"policy table has shape {actions.shape}, expected (G, E+1) = {want}")
    if not np.issubdtype(actions.dtype, np.integer):
        raise PolicyError(f"policy table must hold integer speed levels, got dtype {actions.dtype}")
    decisions = actions[:, 1:]
    if decisions.size and (decisions.min() < 0 or decisions.max() >= model.A):
        bad = np.argwhere((decisions < 0) | (decisions >= model.A))[0]
        g, e = int(bad[0]), int(bad[1]) + 1
        raise PolicyError(
            f"policy table: actions[{g}][{e}] = {int(actions[g, e])} is not a speed level 0..{model.A - 1}"
        )
    return actions.astype(np.int64, copy=False)


@dataclass(frozen=True)
class Flights:
    """Every flying state's flight to its next return point, shapes (G, E+1) unless said otherwise.

    The undiscounted sums run over the flying slots, the depleted slot and the expected charging
    time, so that `slots` at a return point counts one renewal cycle's slots (each charge adds 1 + z).
    """

    target: IntArray
    """g*: where the UAV next depletes (and so returns, full)."""
    reward: FloatArray
    """Expected reward collected until the return point (charging slots earn 0)."""
    slots: FloatArray
    """Expected slots until the return point: flying slots + 1 + z."""
    packets: FloatArray
    """Expected packets collected until the return point."""
    energy: FloatArray
    """Energy units spent until the return point."""
    discounted_reward: FloatArray | None
    """Expected discounted reward until the return point (when a discount was asked for)."""
    discount: FloatArray | None
    """Expected discount factor applied to the return point's value, E[γ^T]."""


def charging_discount(gamma: float, z: float) -> float:
    """k with V(CH g) = k·V(g, E): the swap ends after a geometric time T of mean z, so
    k = E[γ^T] = (γ/z) / (1 − γ(1 − 1/z))."""
    q = 1.0 / z
    return gamma * q / (1.0 - gamma * (1.0 - q))


def away_discount(model: Model, gamma: float) -> FloatArray:
    """E[γ^T] over the time away from each g: out slots, the geometric swap, back slots, shape (G,)."""
    k = charging_discount(gamma, model.scenario.z)
    d: FloatArray = np.power(gamma, model.out_slots + model.back_slots) * k
    return d


def flights(model: Model, actions: IntArray, gamma: float | None = None) -> Flights:
    """Sweep `e = 0..E`: each state's flight is one slot followed by an already known flight, or
    the time away (its expected slots `model.away_slots`) back to its own return point."""
    G, E = model.G, model.E
    gs = np.arange(G)
    target = np.empty((G, E + 1), dtype=np.int64)
    reward = np.empty((G, E + 1))
    slots = np.empty((G, E + 1))
    packets = np.empty((G, E + 1))
    energy = np.empty((G, E + 1))
    disc_reward = disc = None
    away_disc = np.zeros(G)
    if gamma is not None:
        disc_reward = np.empty((G, E + 1))
        disc = np.empty((G, E + 1))
        away_disc = away_discount(model, gamma)

    r_table, cost, adv = model.flying_reward, model.flown_cost, model.flown_advance
    flies, away_slots = model.flies, model.away_slots
    mean_packets = model.mean_packets
    for e in range(E + 1):
        a = actions[:, e]
        flown = flies[gs, e, a]
        g2 = np.where(flown, (gs + adv[gs, a]) % G, 0)
        e2 = np.where(flown, np.maximum(e - cost[gs, a], 0), 0)
        r = np.where(flown, r_table[gs, a], 0.0)
        target[:, e] = np.where(flown, target[g2, e2], gs)
        reward[:, e] = np.where(flown, r + reward[g2, e2], 0.0)
        slots[:, e] = np.where(flown, 1.0 + slots[g2, e2], away_slots)
        packets[:, e] = np.where(flown, mean_packets + packets[g2, e2], 0.0)
        energy[:, e] = np.where(flown, cost[gs, a] + energy[g2, e2], 0.0)
        if disc_reward is not None and disc is not None and gamma is not None:
            disc_reward[:, e] = np.where(flown, r + gamma * disc_reward[g2, e2], 0.0)
            disc[:, e] = np.where(flown, gamma * disc[g2, e2], away_disc)
    return Flights(target, reward, slots, packets, energy, disc_reward, disc)


Table = TypeVar("Table", FloatArray, IntArray)


def at_returns(model: Model, table: Table) -> Table:
    """A (G, E+1) table read at each g's return point (g, return_energy[g]), shape (G,)."""
    out: Table = table[np.arange(model.G), model.return_energy]
    return out


def doubling_rounds(n: int) -> int:
    """Enough pointer-doubling rounds that 2^rounds ≥ n steps."""
    return max(1, int(np.ceil(np.log2(max(n, 2)))) + 1)


@dataclass(frozen=True)
class ReturnCycles:
    """The cycles of the return-point graph `g → g*`, shape (G,) each."""

    cycle: IntArray
    """Canonical id (smallest return point on it) of the cycle each return point ends in."""
    on_cycle: NDArray[np.bool_]
    """Whether a return point lies on its cycle (rather than on the way to it)."""


def return_cycles(next_return: IntArray) -> ReturnCycles:
    """Find the cycles of a functional graph on G nodes by pointer doubling."""
    G = len(next_return)
    jump = next_return.copy()
    smallest = np.minimum(np.arange(G), next_return)
    for _ in range(doubling_rounds(G)):
        # After the rounds, jump = next^(2^k) lands every node on its cycle, and smallest holds the
        # minimum over 2^k steps, which for a node on a cycle covers the whole cycle.
        smallest = np.minimum(smallest, smallest[jump])
        jump = jump[jump]
    on_cycle = np.zeros(G, dtype=bool)
    on_cycle[jump] = True
    return ReturnCycles(smallest[jump], on_cycle)


def cycle_ratio(cycles: ReturnCycles, numerator: FloatArray, denominator: FloatArray) -> FloatArray:
    """Per return point: Σ numerator / Σ denominator over the cycle it ends in (renewal-reward)."""
    G = len(cycles.cycle)
    ids = cycles.cycle[cycles.on_cycle]
    num = np.bincount(ids, weights=numerator[cycles.on_cycle], minlength=G)
    den = np.bincount(ids, weights=denominator[cycles.on_cycle], minlength=G)
    ratio: FloatArray = num[cycles.cycle] / den[cycles.cycle]
    return ratio


def solve_return_values(next_return: IntArray, offset: FloatArray, factor: FloatArray) -> FloatArray:
    """x with x_g = offset_g + factor_g · x_{next(g)}, every |factor| < 1, by pointer doubling."""
    x = offset.astype(float, copy=True)
    f = factor.astype(float, copy=True)
    jump = next_return.copy()
    for _ in range(64):
        if not np.any(np.abs(f) > 1e-17):
            break
        x = x + f * x[jump]
        f = f * f[jump]
        jump = jump[jump]
    return x


def relative_return_values(next_return: IntArray, cycles: ReturnCycles, offset: FloatArray) -> FloatArray:
    """x with x_g = offset_g + x_{next(g)}, pinned to 0 at each cycle's canonical node.

    `offset` must sum to zero around every cycle (as `reward − gain·slots` does), so that the
    pinned solution exists.
    """
    G = len(next_return)
    canonical = cycles.cycle == np.arange(G)
    jump = np.where(canonical, np.arange(G), next_return)
    x = np.where(canonical, 0.0, offset)
    for _ in range(doubling_rounds(G) + 1):
        x = x + x[jump]
        jump = jump[jump]
    return x
