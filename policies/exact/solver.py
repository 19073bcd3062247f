"""Exact optima of the tabular MDP: discounted (policy iteration) and average reward (policy iteration).

Both policy iterations evaluate each policy exactly in closed form (`policies.exact.policy_check`: one sweep
over the energy levels plus pointer doubling over the return points), so a solve on `paper` takes
milliseconds and scales to millions of states. Two cross-checks solve the same problems the
textbook way over the full state space: `value_iteration` (discounted) and
`relative_value_iteration` (average reward, with the aperiodicity transform). The tests hold each
pair against the other and against brute force over every deterministic policy of a tiny world.

Ties between actions are broken towards the current action, then the lowest speed level, so that
the iterations stop and the optimum found is reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policies.exact.evaluation import discounted_values
from policies.exact.policy_check import (
    at_returns,
    check_policy,
    cycle_ratio,
    flights,
    relative_return_values,
    return_cycles,
)
from policies.world.model import FloatArray, IntArray, Model

MAX_POLICY_ITERATIONS = 1000
WARM_START_GAMMA = 0.999
"""A discount close to 1: its optimum is nearly always gain-optimal already (Blackwell), so the
average-reward policy iteration started from it usually stops after a round or two."""


class SolverError(RuntimeError):
    """An iteration did not converge within its budget."""


@dataclass(frozen=True)
class DiscountedSolution:
    values: FloatArray
    """Optimal discounted value of every state, shape (n_states,)."""
    policy: IntArray
    """An optimal deterministic policy `actions[g, e]`, shape (G, E+1) (e = 0 unused, 0)."""
    iterations: int
    gamma: float


@dataclass(frozen=True)
class AverageSolution:
    gain: float
    """Optimal long-run average reward per slot from the start state (0, E)."""
    bias: FloatArray
    """Relative values h of every state (shape (n_states,)), pinned to 0 on each renewal cycle."""
    policy: IntArray
    """A gain-optimal deterministic policy `actions[g, e]`, shape (G, E+1) (e = 0 unused, 0)."""
    iterations: int
    gains: FloatArray
    """Long-run gain of the policy from every state, shape (n_states,)."""


def _decision_q(model: Model, values: FloatArray, gamma: float) -> FloatArray:
    """r(g, a) + γ·values(next) for every flying state and action, shape (G, E+1, A)."""
    q: FloatArray = model.slot_reward + gamma * values[model.flying_next]
    return q


def _improve(model: Model, q: FloatArray, current: IntArray, tol: float) -> IntArray:
    """Greedy policy over decision states, keeping the current action unless beaten by > tol."""
    best = q.max(axis=2)
    keep = np.take_along_axis(q, current[:, :, None], axis=2)[:, :, 0] >= best - tol
    greedy = np.argmax(q >= best[:, :, None] - tol, axis=2)  # lowest level among the (near) best
    policy = np.where(keep, current, greedy).astype(np.int64)
    policy[~model.deciding] = 0  # no decision there: 0, so that tables compare
    return policy


def _tolerance(model: Model) -> float:
    return 1e-10 * max(1.0, float(np.abs(model.flying_reward).max()))


def solve_discounted(model: Model, gamma: float | None = None) -> DiscountedSolution:
    """The discounted optimum by policy iteration with exact evaluation (γ defaults to the scenario's)."""
    gamma = model.scenario.gamma if gamma is None else gamma
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"discount gamma must be in [0, 1), got {gamma!r}")
    tol = _tolerance(model) / (1.0 - gamma)
    policy = np.zeros((model.G, model.E + 1), dtype=np.int64)
    for iteration in range(1, MAX_POLICY_ITERATIONS + 1):
        values = discounted_values(model, policy, gamma)
        improved = _improve(model, _decision_q(model, values, gamma), policy, tol)
        if np.array_equal(improved, policy):
            return DiscountedSolution(values, policy, iteration, gamma)
        policy = improved
    raise SolverError(f"discounted policy iteration did not settle in {MAX_POLICY_ITERATIONS} iterations")


def value_iteration(
    model: Model, gamma: float | None = None, tol: float = 1e-10, max_iterations: int = 1_000_000
) -> DiscountedSolution:
    """The discounted optimum by value iteration over the full state space (a cross-check)."""
    gamma = model.scenario.gamma if gamma is None else gamma
    v = np.zeros(model.n_states)
    policy = np.zeros((model.G, model.E + 1), dtype=np.int64)
    for iteration in range(1, max_iterations + 1):
        new = _bellman_discounted(model, v, gamma)
        delta = float(np.abs(new - v).max())
        v = new
        if delta * gamma / (1.0 - gamma) < tol:
            policy = _improve(model, _decision_q(model, v, gamma), policy, _tolerance(model))
            return DiscountedSolution(v, policy, iteration, gamma)
    raise SolverError(f"value iteration did not converge in {max_iterations} iterations")


def _bellman(model: Model, v: FloatArray, gamma: float) -> FloatArray:
    """One sweep of the Bellman optimality operator over every state (γ = 1: undiscounted)."""
    out = np.empty_like(v)
    # A state that leaves has the same (zero-reward) successor under every action.
    out[: model.n_flying] = _decision_q(model, v, gamma).max(axis=2).ravel()
    q = model.swap_probability
    ch = slice(model.n_flying, model.n_flying + model.G)
    out[ch] = gamma * (q * v[model.resume_state] + (1.0 - q) * v[ch])
    index, nxt, _, _ = model.chain
    if len(index):
        out[index] = gamma * v[nxt]
    return out


def _bellman_discounted(model: Model, v: FloatArray, gamma: float) -> FloatArray:
    return _bellman(model, v, gamma)


# --------------------------------------------------------------------------------------------
# Average reward


def evaluate_average(model: Model, policy: IntArray) -> tuple[FloatArray, FloatArray]:
    """Gain and bias of every state under `policy` (renewal-reward per return cycle), each (n_states,)."""
    z = model.scenario.z
    fl = flights(model, policy)
    next_return = at_returns(model, fl.target)
    cycles = return_cycles(next_return)
    reward, slots = at_returns(model, fl.reward), at_returns(model, fl.slots)
    rho = cycle_ratio(cycles, reward, slots)  # per return point
    x = relative_return_values(next_return, cycles, reward - rho * slots)
    rho_fly = rho[fl.target]
    gains = np.empty(model.n_states)
    bias = np.empty(model.n_states)
    gains[: model.n_flying] = rho_fly.ravel()
    bias[: model.n_flying] = (fl.reward - rho_fly * fl.slots + x[fl.target]).ravel()
    # Away: no reward, the expected slots left until the return point at gain rho, then its bias.
    ch = slice(model.n_flying, model.n_flying + model.G)
    gains[ch] = rho
    bias[ch] = x - rho * (z + model.back_slots)
    index, _, where, left = model.chain
    if len(index):
        gains[index] = rho[where]
        bias[index] = x[where] - rho[where] * (left + np.where(model.chain_before_swap, z, 0.0))
    return gains, bias


def solve_average(model: Model, initial: IntArray | None = None) -> AverageSolution:
    """The average-reward optimum by Howard's (multichain) policy iteration with exact evaluation.

    Each round first lets every decision state move to an action whose successor has a higher
    gain; only when none can does it improve the bias `r + h(next)` among the gain-best actions.
    `initial` is the policy to start from; by default the discounted optimum at `WARM_START_GAMMA`,
    whose iterations are counted in.
    """
    tol = _tolerance(model)
    nxt = model.flying_next
    warm = 0
    if initial is None:
        start = solve_discounted(model, WARM_START_GAMMA)
        policy, warm = start.policy, start.iterations
    else:
        policy = check_policy(model, initial).copy()
    for iteration in range(warm + 1, warm + MAX_POLICY_ITERATIONS + 1):
        gains, bias = evaluate_average(model, policy)
        next_gain = gains[nxt]
        improved = _improve(model, next_gain, policy, tol)
        if np.array_equal(improved, policy):
            best_gain = next_gain.max(axis=2, keepdims=True)
            q = model.slot_reward + bias[nxt]
            # Only actions that keep the best gain may be chosen for their bias.
            q = np.where(next_gain >= best_gain - tol, q, -np.inf)
            improved = _improve(model, q, policy, tol)
            if np.array_equal(improved, policy):
                return AverageSolution(
                    float(gains[model.start_state]), bias, policy, iteration, gains
                )
        policy = improved
    raise SolverError(f"average-reward policy iteration did not settle in {MAX_POLICY_ITERATIONS} iterations")


def relative_value_iteration(
    model: Model, tol: float = 1e-9, tau: float = 0.5, max_iterations: int = 1_000_000
) -> AverageSolution:
    """The average-reward optimum by relative value iteration (a cross-check).

    The aperiodicity transform `P̃ = τP + (1 − τ)I`, `r̃ = τr` keeps the bias and scales the gain
    by τ; without it the nearly periodic laps of the route would keep the iteration from settling.
    It assumes the optimal gain is the same from every state (true of the shipped scenarios).
    """
    G, E = model.G, model.E
    h = np.zeros(model.n_states)
    policy = np.zeros((G, E + 1), dtype=np.int64)
    for iteration in range(1, max_iterations + 1):
        th = tau * _bellman(model, h, 1.0) + (1.0 - tau) * h
        diff = th - h
        lo, hi = float(diff.min()), float(diff.max())
        h = th - th[model.start_state]
        if hi - lo < tol:
            policy = _improve(model, _decision_q(model, h, 1.0), policy, _tolerance(model))
            gains, _ = evaluate_average(model, policy)
            return AverageSolution((lo + hi) / (2.0 * tau), h, policy, iteration, gains)
    raise SolverError(f"relative value iteration did not converge in {max_iterations} iterations")
