"""Deep dueling double Q-learning (D3QL), the paper's Algorithm 1, read top to bottom.

1. the hyperparameters (`D3QLConfig`, one line of doc each; all of them go into the artifact);
2. the dueling network: a shared trunk, a value stream and an advantage stream,
   `Q = V + A − mean(A)`;
3. the uniform replay buffer;
4. the double-Q target: the online network picks the next speed level, the target network values it;
5. the training loop on a `BatchSimulator` (several environments stepped at once with numpy).

Choices beyond the paper, stated here so a reader can check them:

- **The away period is one transition.** Depleted `(g, 0)` and charging `CH(g)` take no decision.
  The last decision of a battery, the slot spent leaving and the whole swap are stored as one
  semi-Markov transition from `(g, e)` to the next decision state `(g', E)`, `τ = 2 + charging
  slots` long; its target discounts the next value by `γ^τ` (SMDP Q-learning, as
  `policies.learn.qlearning` does). The network only ever sees decision states, and its Q-values there
  equal those of the per-slot MDP that the exact solver uses, so the two compare directly.
- **The swap is pooled** (`pool_away_periods`): an away transition is its own deterministic slots
  (the decision's slot if it was flown, the slots flown out and back) around the station's
  geometric swap, which is the same draw wherever the UAV left. Each is valued with its own
  deterministic part times the mean `γ^C` of all the swaps `C` seen so far, `γ^k · mean(γ^C)`,
  instead of its own sampled `γ^(k + C)`. The learner still knows nothing of `z`; it only stops
  paying the variance of one geometric draw per sample, which otherwise drowns the low-energy
  decisions (whether to fly one more slot before leaving) on `tiny` and `paper` alike. (Pooling
  whole away periods by location instead, as before, mixed in the flight world the transitions
  that flew a slot before leaving with those that left at once, one slot shorter, and so misvalued
  exactly the decision to leave.)
- **Average-reward mode** (`objective="average"`): the user judges a policy by its gain, the
  long-run reward per slot, and the γ = 0.9 optimum flies worse than "always slowest" on `paper`
  for z ≥ 10. The average mode trains with a discount near 1 (`average_gamma`, 0.99: its exact
  optimum reaches 99.9% of the optimal gain on `paper` at every z in {5, 10, 20, 30}) and with
  *reward centering*: the reward rate ρ̄ of all experience so far is subtracted from the reward of
  every slot. With γ < 1 that shifts every Q-value by ρ̄/(1 − γ) and leaves the optimal policy
  unchanged, but keeps the network's outputs near zero instead of near ρ/(1 − γ) ≈ 100·Ω, where
  the gaps between speed levels would drown. (Differential targets `r − ρ·τ + Q̂(s')` with a
  learned ρ were tried first: with a network, ρ and the level of Q drift together and the runs
  did not settle; see docs/learning.md.) It also takes more gradient steps per slot
  (`average_updates_per_iteration`, 8 against the discounted mode's 1): the action gaps it must
  resolve are tenths of a reward unit, and the budget counts slots, not gradient steps.
- Rewards are divided by `Ω` inside the learner (a policy-invariant rescale that keeps the
  network's outputs near 1).
- The step size decays geometrically from `learning_rate` to `learning_rate_final` (the paper asks
  for a decreasing `η_t`); epsilon decays linearly from 1 to 0.01 over `exploration_fraction` of
  the run.
- Steps are environment slots: every environment of the batch advances one slot per iteration,
  charging slots included, and each counts as one step.
- **Restarts** (`restart_every`, every 100 slots in the discounted mode; `average_restart_every`,
  off, in the average mode): as in `policies.learn.qlearning`, each environment is put back at
  (0, E) on a staggered timer, so that the start state's chain is flown again after the first
  battery. The discounted mode is judged by the value of (0, E), which rests on the first
  battery's states: in the flight world the UAV comes back with less than E, and where costs
  equal the locations advanced the start chain is never flown again, so without restarts those
  states were seen once per environment, in the random flight before learning started. The
  average mode's gain is decided on the recurrent cycle, not from (0, E). The restart is made at
  the environment's next decision, after the transition it was flying has closed on its true
  successor, so no stored transition ever ends at a state it did not reach.
- **The learning is written out flat** (`FlatLearner`): the online network's parameters are views
  of one flat tensor, and a gradient step is a hand-written forward and backward pass into one
  flat gradient, the norm clip and one fused Adam call; the same algorithm as the modules with
  autograd to float rounding (tested), in fewer operations. An iteration's gradient steps are one
  TorchScript call (`scripted`: the same kernels in the same order, bit for bit,
  without Python's dispatch per operation). Denormal floats are flushed to zero while training
  (`flushed_denormals`): Adam's second moments fall into that range and slowed every step.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn
from torch.jit._fuser import optimized_execution  # torch.jit's, not re-exported for mypy
from torch.nn import functional

from policies.learn.d3ql_config import D3QLConfig, Objective

__all__ = ["D3QLConfig", "DuelingQNetwork", "FlatLearner", "Objective", "Progress", "ReplayBuffer",
           "TrainResult", "double_q_target", "dueling_q", "flushed_denormals", "functional_q",
           "greedy_actions", "network_from_weights", "set_squared_td_gradients", "train"]
from policies.world.model import DEFAULT_WORLD, FloatArray, IntArray, World
from policies.world.scenario import Scenario
from policies.world.simulator import BatchSimulator

# --------------------------------------------------------------------------------------------
# 1. Hyperparameters: `D3QLConfig` in `policies.learn.d3ql_config` (one line of doc per field), so that
#    the command line can read them without importing torch.


# --------------------------------------------------------------------------------------------
# 2. The dueling network


def dueling_q(value: torch.Tensor, advantage: torch.Tensor) -> torch.Tensor:
    """Q(s, a) = V(s) + A(s, a) − mean_a' A(s, a'): the paper's eq. (11), identifiable V and A."""
    return value + advantage - advantage.mean(dim=1, keepdim=True)


class DuelingQNetwork(nn.Module):
    """(c, l, e) normalised → Q-value of each speed level, through a value and an advantage stream."""

    def __init__(self, n_actions: int, hidden: int) -> None:
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(3, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.value = nn.Linear(hidden, 1)
        self.advantage = nn.Linear(hidden, n_actions)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.trunk(x)
        return dueling_q(self.value(h), self.advantage(h))

    def layers(self) -> tuple[torch.Tensor, ...]:
        """The parameters in the order `functional_q` and `set_squared_td_gradients` take them."""
        first, second = self.trunk[0], self.trunk[2]
        assert isinstance(first, nn.Linear) and isinstance(second, nn.Linear)
        return (first.weight, first.bias, second.weight, second.bias, self.value.weight, self.value.bias,
                self.advantage.weight, self.advantage.bias)


def functional_q(layers: tuple[torch.Tensor, ...], x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor,
                                                                            torch.Tensor]:
    """`DuelingQNetwork.forward` op for op (the same values bit for bit), without the modules' call
    overhead; also returns the two hidden activations, for `set_squared_td_gradients`."""
    w1, b1, w2, b2, wv, bv, wa, ba = layers
    h1 = torch.relu(functional.linear(x, w1, b1))
    h2 = torch.relu(functional.linear(h1, w2, b2))
    return dueling_q(functional.linear(h2, wv, bv), functional.linear(h2, wa, ba)), h1, h2


def set_squared_td_gradients(network: DuelingQNetwork, s: torch.Tensor, a: torch.Tensor,
                             y: torch.Tensor) -> None:
    """Set each parameter's `.grad` to the gradient of `mean((y − Q(s, a))²)`.

    The backward pass written out with the very ops autograd runs for this network (the same
    matrix products, reductions and masks, in the same layouts), so the gradients equal
    `loss.backward()`'s bit for bit (tested); it skips the graph's bookkeeping, which costs more
    than the arithmetic at these sizes.
    """
    layers = network.layers()
    _, _, w2, _, wv, _, wa, _ = layers
    q_all, h1, h2 = functional_q(layers, s)
    batch, n_actions = q_all.shape
    index = a.unsqueeze(1)
    td = y - q_all.gather(1, index).squeeze(1)
    # d loss / d Q(s, a): the mean's 1/B times the square's 2·td, negated (td = y − q).
    g_td = torch.ones((), dtype=td.dtype).expand(batch) / batch * (2 * td)
    g_q = torch.zeros_like(q_all).scatter_add_(1, index, (-g_td).unsqueeze(1))
    # Through Q = V + A − mean(A).
    g_mean = (-g_q).sum(1, keepdim=True)
    g_adv = g_q + g_mean.expand(batch, n_actions) / n_actions
    g_value = g_q.sum(1, keepdim=True)
    g_h2 = torch.ops.aten.threshold_backward(g_value.mm(wv) + g_adv.mm(wa), h2, 0)
    g_h1 = torch.ops.aten.threshold_backward(g_h2.mm(w2), h1, 0)
    grads = (g_h1.t().mm(s), g_h1.sum(0, keepdim=True).view(-1), g_h2.t().mm(h1),
             g_h2.sum(0, keepdim=True).view(-1), g_value.t().mm(h2), g_value.sum(0, keepdim=True).view(-1),
             g_adv.t().mm(h2), g_adv.sum(0, keepdim=True).view(-1))
    for parameter, grad in zip(layers, grads, strict=True):
        parameter.grad = grad


def normalised_inputs(
    scenario: Scenario, cell: NDArray[Any], location: NDArray[Any], energy: NDArray[Any]
) -> NDArray[np.float32]:
    """The network's input: cell, location and energy each scaled to [−1, 1], shape (n, 3)."""
    c = np.asarray(cell, dtype=np.float32) / max(scenario.N - 1, 1)
    l = np.asarray(location, dtype=np.float32) / max(scenario.L - 1, 1)  # noqa: E741 (the paper's l)
    e = np.asarray(energy, dtype=np.float32) / scenario.E
    scaled: NDArray[np.float32] = (np.stack([c, l, e], axis=1) * 2 - 1).astype(np.float32)
    return scaled


def decision_state_inputs(scenario: Scenario) -> NDArray[np.float32]:
    """Inputs of every decision state (g, e), 1 ≤ e ≤ E, in the order g-major, shape (G·E, 3)."""
    g_grid, e_grid = np.meshgrid(np.arange(scenario.G), np.arange(1, scenario.E + 1), indexing="ij")
    g, e = g_grid.ravel(), e_grid.ravel()
    return normalised_inputs(scenario, g // scenario.L, g % scenario.L, e)


def greedy_actions(network: nn.Module, scenario: Scenario) -> IntArray:
    """The greedy speed level of every state as the project's table `actions[g, e]` (e = 0 → 0)."""
    with torch.no_grad():
        q = network(torch.from_numpy(decision_state_inputs(scenario)))
    actions = np.zeros((scenario.G, scenario.E + 1), dtype=np.int64)
    actions[:, 1:] = q.argmax(dim=1).numpy().reshape(scenario.G, scenario.E)
    return actions


# --------------------------------------------------------------------------------------------
# 3. Uniform replay


class ReplayBuffer:
    """A ring of semi-Markov transitions, sampled uniformly.

    Each holds the input of the decision state, the speed level, the reward of the decision's slot,
    the discount `γ^τ` and the discounted slot count `1 + γ + … + γ^(τ−1)` of the `τ` slots until
    the next decision, whether it spans an away period, the discount `γ^k` of its `k` slots outside
    the swap (its own discount when it spans none), and the next decision state's input.
    """

    def __init__(self, capacity: int, rng: np.random.Generator) -> None:
        self.capacity = capacity
        self.rng = rng
        self.inputs = np.zeros((capacity, 3), dtype=np.float32)
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.discounts = np.zeros(capacity, dtype=np.float32)
        self.spans = np.zeros(capacity, dtype=np.float32)
        self.away = np.zeros(capacity, dtype=bool)
        self.unswapped = np.ones(capacity)
        self.next_inputs = np.zeros((capacity, 3), dtype=np.float32)
        self.size = 0
        self._next = 0

    def add(self, inputs: NDArray[np.float32], actions: IntArray, rewards: FloatArray,
            discounts: FloatArray, spans: FloatArray, away: NDArray[np.bool_],
            next_inputs: NDArray[np.float32], unswapped: FloatArray | None = None) -> None:
        """`unswapped`: `γ^k` of each transition's `k` slots outside the swap (default: `discounts`)."""
        k = len(actions)
        idx: slice | IntArray = slice(self._next, self._next + k)  # the same rows as the ring's indices
        if self._next + k > self.capacity:
            idx = (self._next + np.arange(k)) % self.capacity
        self.inputs[idx] = inputs
        self.actions[idx] = actions
        self.rewards[idx] = rewards
        self.discounts[idx] = discounts
        self.spans[idx] = spans
        self.away[idx] = away
        self.unswapped[idx] = discounts if unswapped is None else unswapped
        self.next_inputs[idx] = next_inputs
        self._next = int((self._next + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def sample(self, batch_size: int, swap_discount: float | None = None,
               gamma: float | None = None) -> tuple[torch.Tensor, ...]:
        """A uniform mini-batch. Given the mean `γ^C` of the swaps and `γ`, an away transition takes
        the discount `γ^k · swap_discount` and the matching slot count `(1 − discount) / (1 − γ)`."""
        idx = self.rng.integers(0, self.size, size=batch_size)
        discounts, spans = self.discounts[idx], self.spans[idx]
        if swap_discount is not None and gamma is not None:
            away = self.away[idx]
            pooled = self.unswapped[idx] * swap_discount
            discounts = np.where(away, pooled.astype(np.float32), discounts)
            spans = np.where(away, ((1 - pooled) / (1 - gamma)).astype(np.float32), spans)
        return (
            torch.from_numpy(self.inputs[idx]),
            torch.from_numpy(self.actions[idx]),
            torch.from_numpy(self.rewards[idx]),
            torch.from_numpy(discounts),
            torch.from_numpy(spans),
            torch.from_numpy(self.next_inputs[idx]),
        )


# --------------------------------------------------------------------------------------------
# 4. The double-Q target


def double_q_target(
    reward: torch.Tensor, discount: torch.Tensor, span: torch.Tensor,
    next_q_online: torch.Tensor, next_q_target: torch.Tensor, center: float = 0.0,
) -> torch.Tensor:
    """Y = r − ρ̄·span + γ^τ · Q̂(s', argmax_a' Q(s', a')), span = 1 + γ + … + γ^(τ−1).

    The online network picks the next speed level, the target network values it (double Q).
    `center` ρ̄ is subtracted from the reward of every slot of the transition (reward centering):
    with γ < 1 that shifts every value by ρ̄/(1 − γ) and leaves the optimal policy unchanged.
    """
    best = next_q_online.argmax(dim=1, keepdim=True)
    next_value = next_q_target.gather(1, best).squeeze(1)
    return reward - center * span + discount * next_value


# --------------------------------------------------------------------------------------------
# 5. Training


@dataclass(frozen=True)
class Progress:
    """What the loop reports every so often."""

    steps: int
    """Environment steps so far."""
    steps_per_second: float
    epsilon: float
    reward_rate: float
    """Reward per slot of all experience so far (exploration included)."""
    actions: IntArray
    """The greedy policy now, as `actions[g, e]`."""


@dataclass(frozen=True)
class TrainResult:
    actions: IntArray
    """The final greedy policy, `actions[g, e]`."""
    weights: dict[str, NDArray[np.float32]]
    """The online network's state, one numpy array per parameter (for `policy.npz`)."""
    config: D3QLConfig
    steps: int
    seconds: float
    reward_rate: float
    checkpoints: list[Progress] = field(default_factory=list)


def seed_everything(seed: int, threads: int) -> None:
    """Make a CPU run reproducible from its seed."""
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(threads)


def _denormals_flushed() -> bool:
    return float(torch.tensor([1e-39], dtype=torch.float32).mul(1.0)[0]) == 0.0


@contextmanager
def flushed_denormals() -> Iterator[None]:
    """Denormal floats flushed to zero while inside, the previous setting restored after.

    Adam's second moments of rarely moved weights (and the products of tiny gradients) fall into
    the denormal range, where the CPU computes many times slower: unflushed, the fused Adam step
    took 175 µs instead of 17 (`cProfile` of a training run), a third of the average mode's time.
    The setting is the thread's floating-point state, seen by all code (numpy, Hypothesis), so
    it is not left on.
    """
    before = _denormals_flushed()
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(before)


def train(scenario: Scenario, steps: int, seed: int, config: D3QLConfig | None = None, *,
          report_every: int = 0, on_progress: Callable[[Progress], None] | None = None,
          world: World = DEFAULT_WORLD) -> TrainResult:
    """Train D3QL for `steps` environment steps in `world`; report the greedy policy every
    `report_every` steps. Denormal floats are flushed to zero meanwhile (`flushed_denormals`)."""
    with flushed_denormals():
        return _train(scenario, steps, seed, config, report_every, on_progress, world)


def _train(scenario: Scenario, steps: int, seed: int, config: D3QLConfig | None, report_every: int,
           on_progress: Callable[[Progress], None] | None, world: World) -> TrainResult:
    cfg = config or D3QLConfig()
    seed_everything(seed, cfg.torch_threads)
    rng = np.random.default_rng(seed)
    sim = BatchSimulator(scenario, n=cfg.n_envs, seed=seed, world=world)
    A, n = scenario.A, cfg.n_envs
    average = cfg.objective == "average"
    gamma = cfg.average_gamma if average else scenario.gamma
    updates = cfg.average_updates_per_iteration if average else cfg.updates_per_iteration
    restart_every = cfg.average_restart_every if average else cfg.restart_every
    reward_scale = 1.0 / scenario.reward.omega

    online = DuelingQNetwork(A, cfg.hidden)
    learner = FlatLearner(online, cfg)
    buffer = ReplayBuffer(cfg.buffer_size, rng)
    layers = [p.detach() for p in online.layers()]  # views of the learner's flat parameters

    iterations = max(1, math.ceil(steps / n))
    decay_iterations = max(1, int(cfg.exploration_fraction * iterations))
    start_iteration = cfg.learning_starts // n
    lr_ratio = cfg.learning_rate_final / cfg.learning_rate
    target_every = max(1, cfg.target_update_interval // n)
    # Reward per slot of all experience so far (scaled): the centre ρ̄ of reward centering.
    experience_reward, experience_slots = 0.0, 0
    # The swaps seen so far (the geometric part of every away period): how many, and the sum of γ^C.
    swaps, swap_discount_sum = 0, 0.0

    # The decision each environment took last, waiting for the next decision state to close it.
    pending = np.zeros(n, dtype=bool)
    pending_inputs = np.zeros((n, 3), dtype=np.float32)
    pending_action = np.zeros(n, dtype=np.int64)
    pending_reward = np.zeros(n)
    pending_slots = np.zeros(n, dtype=np.int64)
    pending_swap_slots = np.zeros(n, dtype=np.int64)

    # Restarts at (0, E) (as in policies.learn.qlearning): due on a staggered timer, made at the
    # environment's next decision, once the transition it was flying has closed on its true successor.
    phase = (np.arange(n) * restart_every) // n if restart_every > 0 else np.zeros(n, dtype=np.int64)
    restart_due = np.zeros(n, dtype=bool)

    # The network's input of every (g, e), looked up instead of computed each slot (the same numbers).
    g_grid, e_grid = np.meshgrid(np.arange(scenario.G), np.arange(scenario.E + 1), indexing="ij")
    g_all, L = g_grid.ravel(), scenario.L
    state_inputs = normalised_inputs(scenario, g_all // L, g_all % L, e_grid.ravel()).reshape(
        scenario.G, scenario.E + 1, 3)

    checkpoints: list[Progress] = []
    scripted(_gradient_steps)  # compiled once per process, before the clock starts
    started = time.perf_counter()
    for it in range(iterations):
        epsilon = cfg.epsilon_start + (cfg.epsilon_end - cfg.epsilon_start) * min(1.0, it / decay_iterations)
        deciding = sim.deciding()
        actions = np.zeros(n, dtype=np.int64)
        if deciding.any():
            inputs = state_inputs[sim.g[deciding], sim.e[deciding]]
            close = pending[deciding]
            if close.any():
                closed_reward = pending_reward[deciding][close] * reward_scale
                closed_slots = pending_slots[deciding][close]
                discount: FloatArray = np.power(gamma, closed_slots, dtype=np.float64)
                span: FloatArray = (1 - discount) / (1 - gamma)
                away = closed_slots > 1
                swap_slots = pending_swap_slots[deciding][close]
                unswapped: FloatArray = np.power(gamma, closed_slots - swap_slots, dtype=np.float64)
                buffer.add(pending_inputs[deciding][close], pending_action[deciding][close],
                           closed_reward, discount, span, away, inputs[close], unswapped)
                experience_reward += float(closed_reward.sum())
                experience_slots += int(closed_slots.sum())
                swaps += int(away.sum())
                swap_discount_sum += float(np.power(gamma, swap_slots[away], dtype=np.float64).sum())
            restart = restart_due & deciding
            if restart.any():
                sim.reset(restart)
                restart_due &= ~restart
                inputs = state_inputs[sim.g[deciding], sim.e[deciding]]
            with torch.no_grad():  # the module's forward op for op, without its call overhead
                greedy = _greedy_levels(layers, torch.from_numpy(inputs)).numpy()
            explore = rng.random(len(greedy)) < epsilon
            chosen = np.where(explore, rng.integers(0, A, size=len(greedy)), greedy)
            actions[deciding] = chosen
            pending[deciding] = True
            pending_inputs[deciding] = inputs
            pending_action[deciding] = chosen
            pending_slots[deciding] = 0
            pending_swap_slots[deciding] = 0
        pending_swap_slots += sim.swapping()
        result = sim.step(actions)
        pending_reward[deciding] = result.reward[deciding]
        pending_slots += 1
        if restart_every > 0:
            restart_due |= (it + 1 + phase) % restart_every == 0

        if it >= start_iteration and buffer.size >= cfg.batch_size:
            center = experience_reward / experience_slots if cfg.center_rewards and experience_slots else 0.0
            fraction = (it - start_iteration) / max(1, iterations - start_iteration)
            learning_rate = cfg.learning_rate * lr_ratio**fraction
            swap_discount = swap_discount_sum / max(swaps, 1) if cfg.pool_away_periods else None
            learner.learn(buffer, updates, center, swap_discount, gamma, learning_rate)
            if (it - start_iteration) % target_every == 0:
                learner.update_target()

        done = (it + 1) * n
        if on_progress is not None and report_every > 0 and (
            done // report_every > (done - n) // report_every or it == iterations - 1
        ):
            progress = Progress(
                steps=done,
                steps_per_second=done / max(time.perf_counter() - started, 1e-9),
                epsilon=epsilon,
                reward_rate=experience_reward / max(experience_slots, 1) / reward_scale,
                actions=greedy_actions(online, scenario),
            )
            checkpoints.append(progress)
            on_progress(progress)

    seconds = time.perf_counter() - started
    weights = {name: t.detach().numpy().copy() for name, t in online.state_dict().items()}
    return TrainResult(
        actions=greedy_actions(online, scenario),
        weights=weights,
        config=cfg,
        steps=iterations * n,
        seconds=seconds,
        reward_rate=experience_reward / max(experience_slots, 1) / reward_scale,
        checkpoints=checkpoints,
    )


class FlatLearner:
    """The online network's parameters as views of one flat tensor, and the learning on it.

    The module keeps its parameters (its forward pass, `state_dict` and greedy actions are
    unchanged), but their storage is one flat tensor laid out `w1, b1, w2, b2, wv, wa, bv, ba`, so
    the value and advantage heads are one `(1 + A) × hidden` layer, with `Q = V + A − mean(A)`
    folded into its weights. The target network is a copy of the flat tensor. A gradient step is
    then the forward pass of the batch's states and next states together (the online network
    picks the next level), the backward pass written out as in `set_squared_td_gradients` but
    through the merged head and into one flat gradient (each slice written in place), the
    norm clip on that gradient and one fused Adam call on one tensor: about half the operations
    of the step on the modules, the same algorithm (Adam with PyTorch's defaults, the clip of
    `clip_grad_norm_`). The target network's values of all the iteration's mini-batches are
    computed in one pass, since it changes only between iterations.
    """

    def __init__(self, online: DuelingQNetwork, cfg: D3QLConfig) -> None:
        first, second = online.trunk[0], online.trunk[2]
        assert isinstance(first, nn.Linear) and isinstance(second, nn.Linear)
        params = [first.weight, first.bias, second.weight, second.bias, online.value.weight,
                  online.advantage.weight, online.value.bias, online.advantage.bias]
        self.cfg = cfg
        self.n_actions = online.advantage.out_features
        self.flat = torch.cat([p.detach().reshape(-1) for p in params])
        self.grad = torch.zeros_like(self.flat)
        self.exp_avg = torch.zeros_like(self.flat)
        self.exp_avg_sq = torch.zeros_like(self.flat)
        self.step = torch.zeros((), dtype=torch.float32)
        self.target = self.flat.clone()
        self._shapes = [tuple(p.shape) for p in params]
        self._offsets = np.concatenate([[0], np.cumsum([p.numel() for p in params])]).astype(int)
        for p, view in zip(params, self._split(self.flat), strict=True):
            p.data = view  # the module now reads (and `state_dict` returns) the flat tensor's views
        self.online_layers = self._layers(self.flat)
        self.target_layers = self._layers(self.target)
        self.grad_layers = self._layers(self.grad)
        self._adam = [[self.flat], [self.grad], [self.exp_avg], [self.exp_avg_sq], [], [self.step]]
        # Q = (V, A) · M: M's first row is ones (V), the rest I − 1/A (A − mean(A)); kept as Mᵀ.
        a = self.n_actions
        self._dueling_t = torch.cat([torch.ones(a, 1), torch.eye(a) - 1.0 / a], dim=1)

    def _split(self, flat: torch.Tensor) -> list[torch.Tensor]:
        o = self._offsets
        return [flat[o[i]:o[i + 1]].view(shape) for i, shape in enumerate(self._shapes)]

    def _layers(self, flat: torch.Tensor) -> list[torch.Tensor]:
        """(w1, b1, w2, b2, head weight, head bias): the heads' rows are the value's, then A advantages."""
        w1, b1, w2, b2, wv, _, _, _ = self._split(flat)
        o = self._offsets
        head_w = flat[o[4]:o[6]].view(1 + self.n_actions, wv.shape[1])
        return [w1, b1, w2, b2, head_w, flat[o[6]:o[8]]]

    def update_target(self) -> None:
        self.target.copy_(self.flat)

    @torch.no_grad()
    def learn(self, buffer: ReplayBuffer, updates: int, center: float, swap_discount: float | None,
              gamma: float, learning_rate: float) -> None:
        """`updates` gradient steps, each on the squared TD error of its own uniform mini-batch.

        The arithmetic is `_gradient_steps`, run as TorchScript (`scripted`)."""
        b = self.cfg.batch_size
        s, a, r, discount, span, s_next = buffer.sample(updates * b, swap_discount, gamma)
        scripted(_gradient_steps)(
            self.online_layers, self.target_layers, self.grad_layers, self._dueling_t, self._adam,
            s, a, r, discount, span, s_next, updates, b, center, self.cfg.grad_clip, learning_rate)


def _gradient_steps(online: list[torch.Tensor], target: list[torch.Tensor], grads: list[torch.Tensor],
                    dueling_t: torch.Tensor, adam: list[list[torch.Tensor]], s: torch.Tensor,
                    a: torch.Tensor, r: torch.Tensor, discount: torch.Tensor, span: torch.Tensor,
                    s_next: torch.Tensor, updates: int, b: int, center: float, clip: float,
                    learning_rate: float) -> None:
    """`FlatLearner.learn`'s `updates` gradient steps on the sampled `updates · b` transitions.

    `online`, `target`, `grads`: `FlatLearner._layers` of the flat parameters, the target's copy
    and the flat gradient; `adam`: `[[flat], [grad], [exp_avg], [exp_avg_sq], [], [step]]`, the
    fused Adam call's lists (passed in, so that TorchScript sees whose tensors the call mutates:
    on lists built inside it dropped the call as dead code). Written in the subset of Python that
    TorchScript compiles (indexing, no tuple unpacking of lists), op for op the loop it replaced.
    """
    A = dueling_t.shape[0]
    w1, b1, w2, b2, head_w, head_b = online[0], online[1], online[2], online[3], online[4], online[5]
    g_w1, g_b1, g_w2, g_b2, g_head_w, g_head_b = grads[0], grads[1], grads[2], grads[3], grads[4], grads[5]
    # The target network's values of all the mini-batches' next states, in one pass.
    t_w = dueling_t.mm(target[4])
    t_b = dueling_t.mv(target[5])
    t_h1 = torch.relu(functional.linear(s_next, target[0], target[1]))
    t_h2 = torch.relu(functional.linear(t_h1, target[2], target[3]))
    targets = functional.linear(t_h2, t_w, t_b).view(updates, b, A).unbind(0)
    bases = (r - center * span).view(updates, b).unbind(0)
    discounts = discount.view(updates, b).unbind(0)
    inputs = torch.cat([s.view(updates, b, 3), s_next.view(updates, b, 3)], dim=1).unbind(0)
    indices = a.view(updates, b, 1).unbind(0)
    # d mean((y − Q(s, a))²) / d Q(s, a) = −2·td / B, at the batch's own speed levels.
    slopes = torch.zeros((updates, b, A)).scatter_(2, a.view(updates, b, 1), -2.0 / b).unbind(0)
    for u in range(updates):
        x = inputs[u]
        q_w = dueling_t.mm(head_w)
        q_b = dueling_t.mv(head_b)
        h1 = torch.relu(functional.linear(x, w1, b1))
        h2 = torch.relu(functional.linear(h1, w2, b2))
        q = functional.linear(h2, q_w, q_b)
        s_u, q_s, h1, h2 = x[:b], q[:b], h1[:b], h2[:b]
        y = bases[u] + discounts[u] * targets[u].gather(1, q[b:].argmax(dim=1, keepdim=True)).squeeze(1)
        g_q = slopes[u] * (y - q_s.gather(1, indices[u]).squeeze(1)).unsqueeze(1)
        g_head = g_q.mm(dueling_t)
        g_h2 = torch.ops.aten.threshold_backward(g_q.mm(q_w), h2, 0)
        g_h1 = torch.ops.aten.threshold_backward(g_h2.mm(w2), h1, 0)
        torch.mm(g_h1.t(), s_u, out=g_w1)
        torch.sum(g_h1, dim=0, out=g_b1)
        torch.mm(g_h2.t(), h1, out=g_w2)
        torch.sum(g_h2, dim=0, out=g_b2)
        torch.mm(g_head.t(), h2, out=g_head_w)
        torch.sum(g_head, dim=0, out=g_head_b)
        # The clip of `clip_grad_norm_` (× min(1, clip / (‖g‖ + 10⁻⁶))), as Adam's divisor.
        scale: torch.Tensor | None = None
        if clip > 0:
            scale = torch.linalg.vector_norm(adam[1][0]).add_(1e-6).div_(clip).clamp_(min=1.0)
        adam[5][0].add_(1)
        torch.ops.aten._fused_adam_(adam[0], adam[1], adam[2], adam[3], adam[4], adam[5],
                                    lr=learning_rate, beta1=0.9, beta2=0.999, weight_decay=0.0,
                                    eps=1e-8, amsgrad=False, maximize=False, grad_scale=scale)


def _greedy_levels(layers: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """The greedy speed level of each input: `DuelingQNetwork.forward` op for op (`layers` in the
    order of `DuelingQNetwork.layers`), then the argmax. Called by Python, without the modules'
    call overhead; TorchScript gains nothing here: after the learning steps this 16-row forward
    is slowed by a cold cache (29 µs alone, 85 after `learn`), not by dispatch."""
    h1 = torch.relu(functional.linear(x, layers[0], layers[1]))
    h2 = torch.relu(functional.linear(h1, layers[2], layers[3]))
    value = functional.linear(h2, layers[4], layers[5])
    advantage = functional.linear(h2, layers[6], layers[7])
    return (value + advantage - advantage.mean(dim=1, keepdim=True)).argmax(dim=1)


_SCRIPTED: dict[str, Callable[..., Any]] = {}


def scripted(function: Callable[..., Any]) -> Callable[..., Any]:
    """`function` compiled by TorchScript once per process, and run with the graph executor's
    optimisations off (`optimized_execution(False)`).

    TorchScript calls the very ATen kernels the Python code calls, in the same order on the same
    shapes, so the weights come out bit for bit (tested: `tests/policies/test_d3ql_identity.py`,
    scripted and not); what it saves is Python's dispatch of each small operation, most of a
    gradient step's cost beside its matrix products. With the optimisations off no pass rewrites
    the graph on the fly (fusing, batching matrix products). torch 2.13 deprecates
    `torch.jit.script` (its warning is silenced here; `torch.compile` generates its own kernels
    and would not be bit for bit); where it cannot compile, the function runs in Python.
    """
    compiled = _SCRIPTED.get(function.__name__)
    if compiled is None:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                script = torch.jit.script(function)
        except (RuntimeError, OSError, AttributeError):  # no TorchScript, or no source to compile
            compiled = function
        else:
            def compiled(*args: Any) -> Any:
                with optimized_execution(False):
                    return script(*args)

        _SCRIPTED[function.__name__] = compiled
    return compiled


def network_from_weights(weights: dict[str, NDArray[Any]], n_actions: int) -> DuelingQNetwork:
    """Rebuild the online network from the arrays stored in `policy.npz`."""
    hidden = int(weights["value.weight"].shape[1])
    network = DuelingQNetwork(n_actions, hidden)
    network.load_state_dict({k: torch.from_numpy(np.asarray(v)) for k, v in weights.items()})
    return network.eval()
