"""Tabular Q-learning as in the paper's section IV, trained on a batch of simulated UAVs.

The update is the paper's (Watkins): `Q(s, a) ← Q(s, a) + β [r + γ max_a' Q(s', a') − Q(s, a)]`,
with `β = 0.1` (or a per-pair schedule meeting the paper's conditions Σβ = ∞, Σβ² < ∞), `γ` from
the scenario and ε-greedy exploration with ε falling from 1 to 0.01.

States that take no decision (the depleted slot spent leaving the route, and charging `CH(g)`)
have one learnt value each instead of a row of action values, updated by the same rule with no
choice: `V(s) ← V(s) + β [r + γ·value(s') − V(s)]`, where `value(s')` is `max_a' Q(s', a')` when
`s'` decides and `V(s')` when it does not. No action is drawn or recorded there. (Jumping from
the last decision straight to the return point with the sampled discount `γ^(2+T)` would be
unbiased too, but the random charging time then puts a variance of order `(0.1·V)²` into every
target before depletion; learning `V(CH g)` averages it out.)

Many environments step at once; when `k` of them update the same (s, a) in one step, the pair
moves as `k` successive updates towards the batch's mean target would move it:
`Q ← Q + (1 − (1 − β)^k)·(mean target − Q)`. The step stays below 1 however large the batch (a
batch never overshoots), and a state that many environments visit together still counts each
visit (an average of the `k` temporal differences taken as one update would count them once).

**Restarts.** `value_start` judges the policy from the start state (0, E), but the task is
continuing: after the first battery the UAV returns wherever it left the route, and on a world
whose speed costs equal the locations advanced, `g + e` is fixed within a battery, so the start
state's chain of states is one of `G` and the learner rarely sees it again. Every environment is
therefore put back at (0, E) every `restart_every` slots (after the slot's update, so every
target is still the true successor's: Q-learning is off-policy and only the states visited
change), with the restarts staggered evenly across the batch so that the start chain is flown at
every moment of training, not by the whole batch at once.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from policies.exact.evaluation import Figures, exact_figures
from policies.learn.hyperparameters import Range, check_ranges
from policies.world.model import DEFAULT_WORLD, FloatArray, IntArray, World
from policies.world.scenario import Scenario
from policies.world.simulator import BatchSimulator


@dataclass(frozen=True)
class QLearningConfig:
    """Q-learning hyperparameters (paper section VI: β = 0.1, γ = 0.9, ε from 1 to 0.01)."""

    lr: float = 0.1
    """Learning rate β (the starting rate under the 'visits' schedule)."""
    lr_schedule: Literal["constant", "visits"] = "constant"
    """'constant': β always; 'visits': β·(1 + n(s,a)/lr_visits)^-lr_power, n the pair's updates so far."""
    lr_visits: float = 100.0
    """Updates of a pair after which the 'visits' schedule has fallen noticeably."""
    lr_power: float = 0.6
    """Exponent of the 'visits' schedule, in (0.5, 1] so that Σβ = ∞ and Σβ² < ∞."""
    gamma: float | None = None
    """Discount γ; None takes the scenario's learning.gamma."""
    epsilon_start: float = 1.0
    """Exploration rate at the first step."""
    epsilon_end: float = 0.01
    """Exploration rate once the decay is over."""
    epsilon_decay: float = 0.8
    """Fraction of the training steps over which ε falls linearly from epsilon_start to epsilon_end."""
    envs: int = 256
    """Simulated UAVs stepped together."""
    q_init: float | None = None
    """Initial value of every table entry; None: Ω / (1 − γ), see `initial_value`."""
    restart_every: int = 1000
    """Slots between restarts of each environment at (0, E), staggered across the batch (0: never)."""
    restart_stagger: bool = True
    """Spread the restarts evenly over the interval; False restarts the whole batch at once."""
    eval_every: int = 0
    """Record the greedy policy's exact figures every this many environment steps (0: 20 points)."""

    def __post_init__(self) -> None:
        check_ranges(self, QLEARNING_RANGES)


QLEARNING_RANGES = {
    "lr": Range(0.0, 1.0, low_open=True),
    "lr_visits": Range(0.0, 1e12, low_open=True),
    "lr_power": Range(0.5, 1.0, low_open=True),
    "gamma": Range(0.0, 1.0, high_open=True),
    "epsilon_start": Range(0.0, 1.0),
    "epsilon_end": Range(0.0, 1.0),
    "epsilon_decay": Range(0.0, 1.0, low_open=True),
    "envs": Range(1, 65_536),
    "q_init": Range(-1e12, 1e12),
    "restart_every": Range(0, 10**9),
    "eval_every": Range(0, 10**10),
}
"""Every numeric field's admissible values (`check_ranges`); lr_power as the paper's conditions ask."""


@dataclass(frozen=True)
class CurvePoint:
    steps: int
    epsilon: float
    figures: Figures


@dataclass
class QLearningResult:
    q: FloatArray
    """The learnt table Q[g, e, a], shape (G, E+1, A) (row e = 0 unused)."""
    policy: IntArray
    """The greedy policy actions[g, e] (unvisited ties → the slowest level)."""
    steps: int
    """Environment steps taken (slots summed over the batch)."""
    updates: int
    """Table updates made."""
    visits: NDArray[np.int64]
    """How many times each (g, e, a) was flown, shape (G, E+1, A)."""
    seconds: float
    curve: list[CurvePoint] = field(default_factory=list)
    config: QLearningConfig = field(default_factory=QLearningConfig)


def greedy_policy(q: FloatArray) -> IntArray:
    """argmax_a Q[g, e, a], the lowest level on ties; e = 0 set to 0."""
    policy: IntArray = np.argmax(q, axis=2).astype(np.int64)
    policy[:, 0] = 0
    return policy


def epsilon_at(config: QLearningConfig, step: int, total: int) -> float:
    """Linear decay from epsilon_start to epsilon_end over the first epsilon_decay · total steps."""
    span = max(1.0, config.epsilon_decay * total)
    frac = min(1.0, step / span)
    return config.epsilon_start + frac * (config.epsilon_end - config.epsilon_start)


def train(
    scenario: Scenario,
    steps: int,
    seed: int,
    config: QLearningConfig | None = None,
    *,
    progress: bool = True,
    on_curve: Callable[[CurvePoint], None] | None = None,
    world: World = DEFAULT_WORLD,
) -> QLearningResult:
    """Train for `steps` environment steps in `world`; the same seed gives the same table."""
    config = config or QLearningConfig()
    if steps < 1:
        raise ValueError(f"steps must be positive, got {steps}")
    if config.envs < 1:
        raise ValueError(f"envs must be positive, got {config.envs}")
    gamma = scenario.gamma if config.gamma is None else config.gamma
    sim_seed, agent_seed = np.random.SeedSequence(seed).generate_state(2)
    sim = BatchSimulator(scenario, n=config.envs, seed=int(sim_seed), world=world)
    rng = np.random.default_rng(int(agent_seed))
    G, E, A = scenario.G, scenario.E, scenario.A
    n_pairs = G * (E + 1) * A
    q_init = initial_value(scenario, gamma) if config.q_init is None else config.q_init
    q = np.full((G, E + 1, A), q_init)
    q_flat = q.reshape(-1)
    visits = np.zeros(n_pairs, dtype=np.int64)

    n = config.envs
    # The values of the states that take no decision, by state index (see policies.world.model); only
    # the leaving and away entries are used.
    n_states = sim.model.n_states
    v_rest = np.full(n_states, q_init)
    v_visits = np.zeros(n_states, dtype=np.int64)

    # Environment i restarts at the slots t with (t + phase_i) % restart_every == 0, t > 0.
    phase = restart_phases(n, config.restart_every) if config.restart_stagger else np.zeros(n, dtype=np.int64)
    iterations = -(-steps // n)
    eval_every = config.eval_every or max(n, steps // 20)
    next_eval = eval_every
    curve: list[CurvePoint] = []
    updates = 0
    start = time.perf_counter()
    bar = tqdm(total=iterations * n, unit="step", unit_scale=True, disable=not progress, desc="qlearning")
    arange_a = np.arange(A)
    for it in range(iterations):
        done = it * n
        eps = epsilon_at(config, done, steps)
        state = sim.state_indices()
        deciding = sim.deciding()
        idx = np.flatnonzero(deciding)
        row = state[idx] * A  # flat index of (g, e, 0): flying states are numbered g·(E+1) + e
        greedy = np.argmax(q_flat[row[:, None] + arange_a[None, :]], axis=1)
        explore = rng.random(len(idx)) < eps
        taken = np.where(explore, rng.integers(0, A, size=len(idx)), greedy)
        actions = np.zeros(n, dtype=np.int64)
        actions[idx] = taken

        result = sim.step(actions)

        after = sim.state_indices()
        after_deciding = sim.deciding()
        after_row = np.where(after_deciding, after, 0) * A
        best_next = q_flat[after_row[:, None] + arange_a[None, :]].max(axis=1)
        next_value = np.where(after_deciding, best_next, v_rest[after])
        target = result.reward + gamma * next_value
        updates += _update(q_flat, visits, row + taken, target[idx], config)
        rest = np.flatnonzero(~deciding)
        if len(rest):
            updates += _update(v_rest, v_visits, state[rest], target[rest], config)
        if config.restart_every:
            sim.reset((it + 1 + phase) % config.restart_every == 0)
        bar.update(n)

        if done + n >= next_eval or it == iterations - 1:
            point = CurvePoint(done + n, eps, exact_figures(scenario, greedy_policy(q), world))
            curve.append(point)
            if on_curve is not None:
                on_curve(point)
            bar.set_postfix(gain=f"{point.figures.gain:.3f}", eps=f"{eps:.2f}")
            next_eval += eval_every
    bar.close()
    return QLearningResult(
        q=q,
        policy=greedy_policy(q),
        steps=iterations * n,
        updates=updates,
        visits=visits.reshape(G, E + 1, A),
        seconds=time.perf_counter() - start,
        curve=curve,
        config=config,
    )


def restart_phases(envs: int, every: int) -> IntArray:
    """Phase of each environment's restarts: env i restarts at slots t > 0 with (t + phase_i) % every == 0.

    Spread evenly over the interval, so that about envs / every environments restart in any slot.
    """
    if every <= 0:
        return np.zeros(envs, dtype=np.int64)
    return (np.arange(envs, dtype=np.int64) * every) // envs


def initial_value(scenario: Scenario, gamma: float) -> float:
    """Ω / (1 − γ): the value of earning the flight reward Ω every slot, the scale of every value.

    Chosen by measurement (bench/qlearning_restarts.py, docs/learning.md): a table started at 0
    sits far below every value, so an action tried once looks better than one never tried and
    the greedy policy keeps what it met first; started at the largest slot reward ÷ (1 − γ) it sits
    far above, and the many pairs updated only a few times in a budget keep inflated, noisy
    values. Ω / (1 − γ) needs no knowledge of p and is within a few tens of percent of the values.
    """
    return scenario.reward.omega / (1.0 - gamma)


def _update(
    q_flat: FloatArray, visits: NDArray[np.int64], pair: IntArray, target: FloatArray, config: QLearningConfig
) -> int:
    """One update per distinct (s, a) pair, worth its k visits; returns how many pairs were updated."""
    unique, inverse, counts = np.unique(pair, return_inverse=True, return_counts=True)
    td = np.bincount(inverse, weights=target - q_flat[pair], minlength=len(unique)) / counts
    if config.lr_schedule == "visits":
        lr = config.lr * (1.0 + visits[unique] / config.lr_visits) ** (-config.lr_power)
    else:
        lr = np.full(len(unique), config.lr)
    q_flat[unique] += (1.0 - (1.0 - lr) ** counts) * td
    visits[unique] += counts
    return len(unique)
