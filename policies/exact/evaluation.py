"""How well a deterministic policy flies: exact figures (renewal-reward) and Monte Carlo beside them.

`exact_figures` follows SPEC.md: from the start state `(0, E)` the return points `(g, E)` the UAV
comes back to after each charge form a cycle; the gain is the expected reward over that cycle
divided by its expected slots (each charge adding `1 + z`), throughput and energy per slot
likewise. `value_start` is the exact discounted value of `(0, E)` with the scenario's `γ`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache
from statistics import NormalDist

import numpy as np

from policies.exact.policy_check import (
    at_returns,
    charging_discount,
    check_policy,
    cycle_ratio,
    flights,
    return_cycles,
    solve_return_values,
)
from policies.world.model import DEFAULT_WORLD, FloatArray, IntArray, Model, World
from policies.world.scenario import Scenario
from policies.world.simulator import BatchSimulator


@lru_cache(maxsize=32)
def model_of(scenario: Scenario, world: World = DEFAULT_WORLD) -> Model:
    """One `Model` per scenario and world, so that repeated evaluations reuse its arrays."""
    return Model(scenario, world)


@dataclass(frozen=True)
class Figures:
    """Exact long-run figures of a deterministic policy from the start state (0, E)."""

    gain: float
    """Long-run average reward per slot."""
    throughput: float
    """Long-run packets per slot."""
    energy_per_slot: float
    """Long-run energy units spent per slot (charging slots spend none)."""
    value_start: float
    """Exact discounted value of (0, E) with the scenario's γ."""

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def exact_figures(scenario: Scenario, policy: IntArray, world: World = DEFAULT_WORLD) -> Figures:
    """Gain, throughput, energy per slot (renewal-reward) and discounted start value of `policy`
    in `world` (the flight world unless told otherwise)."""
    model = model_of(scenario, world)
    actions = check_policy(model, policy)
    E = model.E
    fl = flights(model, actions, scenario.gamma)
    next_return = at_returns(model, fl.target)
    cycles = return_cycles(next_return)
    slots = at_returns(model, fl.slots)
    # The start state (0, E) flies to its first return point, then round the cycle that reaches.
    first = int(fl.target[0, E])
    gain = cycle_ratio(cycles, at_returns(model, fl.reward), slots)[first]
    throughput = cycle_ratio(cycles, at_returns(model, fl.packets), slots)[first]
    energy = cycle_ratio(cycles, at_returns(model, fl.energy), slots)[first]
    assert fl.discounted_reward is not None and fl.discount is not None
    x = solve_return_values(next_return, at_returns(model, fl.discounted_reward),
                            at_returns(model, fl.discount))
    value = fl.discounted_reward[0, E] + fl.discount[0, E] * x[first]
    return Figures(float(gain), float(throughput), float(energy), float(value))


def discounted_values(model: Model, policy: IntArray, gamma: float) -> FloatArray:
    """Exact discounted value of every state under `policy`, shape (n_states,)."""
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"discount gamma must be in [0, 1), got {gamma!r}")
    actions = check_policy(model, policy)
    fl = flights(model, actions, gamma)
    assert fl.discounted_reward is not None and fl.discount is not None
    # x: the value of each return point (g, return_energy[g]).
    x = solve_return_values(at_returns(model, fl.target), at_returns(model, fl.discounted_reward),
                            at_returns(model, fl.discount))
    values = np.empty(model.n_states)
    values[: model.n_flying] = (fl.discounted_reward + fl.discount * x[fl.target]).ravel()
    k = charging_discount(gamma, model.scenario.z)
    values[model.n_flying : model.n_flying + model.G] = k * gamma**model.back_slots * x
    index, _, where, left = model.chain
    if len(index):
        values[index] = gamma**left * np.where(model.chain_before_swap, k, 1.0) * x[where]
    return values


@dataclass(frozen=True)
class MonteCarloEstimate:
    """Average reward per slot over `runs` independent flights of `slots` slots from (0, E)."""

    gain: float
    """Mean over runs of each run's reward per slot."""
    ci_low: float
    ci_high: float
    """Confidence interval of the gain (normal approximation over the runs' means)."""
    throughput: float
    energy_per_slot: float
    runs: int
    slots: int
    confidence: float

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


def monte_carlo(
    scenario: Scenario,
    policy: IntArray,
    *,
    slots: int,
    runs: int,
    seed: int,
    confidence: float = 0.95,
    world: World = DEFAULT_WORLD,
) -> MonteCarloEstimate:
    """Fly `runs` environments for `slots` slots each with the batched simulator, seeded."""
    if runs < 2:
        raise ValueError(f"monte_carlo needs at least 2 runs for an interval, got {runs}")
    if slots < 1:
        raise ValueError(f"monte_carlo needs at least 1 slot, got {slots}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    model = model_of(scenario, world)
    actions = check_policy(model, policy)
    sim = BatchSimulator(scenario, n=runs, seed=seed, world=world)
    reward = np.zeros(runs)
    packets = np.zeros(runs)
    energy = np.zeros(runs)
    for _ in range(slots):
        step = sim.step_policy(actions)
        reward += step.reward
        packets += step.packets
        energy += step.energy_used
    per_run = reward / slots
    mean = float(per_run.mean())
    # Each run's mean over many slots is close to normal; runs are independent.
    half = NormalDist().inv_cdf(0.5 + confidence / 2.0) * float(per_run.std(ddof=1)) / math.sqrt(runs)
    return MonteCarloEstimate(
        gain=mean,
        ci_low=mean - half,
        ci_high=mean + half,
        throughput=float(packets.mean() / slots),
        energy_per_slot=float(energy.mean() / slots),
        runs=runs,
        slots=slots,
        confidence=confidence,
    )
