"""Stable-Baselines3's DQN against this D3QL: steps and wall time to within 1% of the optimum, held.

    .venv/bin/pip install -e '.[bench]'     # stable-baselines3 (torch stays the installed 2.13.0)
    .venv/bin/python bench/d3ql_vs_sb3.py [--seeds 3] [--objective discounted|average]
                                          [--settings matched zoo] [--sb3-steps 100000]
                                          [--d3ql-steps 50000] [--eval-every 2000]

Both learners fly the same world. SB3's DQN is trained on the foundation's Gymnasium environment
(`policies.world.gym_env.FastOrSlowEnv`, one slot a step) with the observation scaled to [−1, 1] as
D3QL's is, in ONE `learn()` call, so its own linear ε schedule runs intact over the whole run;
the exact evaluations happen in a callback and are timed apart. Two SB3 settings:

- `matched`: D3QL's own hyperparameters (two hidden layers of 128, batch, step size, replay
  capacity, learning start, target interval, ε schedule shape, γ of the objective) and **equal
  gradient steps per environment step**: D3QL takes `updates` gradient steps per iteration of its
  16 environments (1 discounted, 8 average), so SB3 gets `train_freq=16, gradient_steps=updates`;
- `zoo`: RL-Zoo's tuned DQN setting for MountainCar-v0 (hyperparams/dqn.yml: step size 4e-3,
  batch 128, buffer 10^4, learning start 1,000, target interval 5,000, train_freq 16,
  gradient_steps 8, ε to 0.07 over 20%, two layers of 256), with γ of the objective (0.9 or 0.99;
  the zoo's 0.98 belongs to MountainCar).

"Within 1%": discounted objective, the greedy policy's exact value at the start state is at least
99% of the optimal one; average objective, its exact gain at least 99% of the optimal gain. The
learners are evaluated every `--eval-every` environment steps, and a run counts as within 1% from
the first evaluation after which **every** later one is (held for the rest of training), not the
first one that touches it. Wall time counts training only. Printed per learner: seeds within 1%
(held), the median over them of the environment steps and seconds of training to get there, the
training throughput, and the final fractions; then the ratio of the wall times.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np

from policies.exact.evaluation import exact_figures
from policies.exact.solver import solve_average, solve_discounted
from policies.learn import d3ql
from policies.world.gym_env import FastOrSlowEnv
from policies.world.model import IntArray, Model
from policies.world.scenario import Scenario, load


class ScaledObservation(gym.ObservationWrapper[np.ndarray, np.int64, np.ndarray]):
    """(c, l, e) → [−1, 1]³ the way D3QL scales its input (charging, e = −1, lands just below −1)."""

    def __init__(self, env: FastOrSlowEnv) -> None:
        super().__init__(env)
        sc = env.scenario
        self.scale = np.array([2 / max(sc.N - 1, 1), 2 / max(sc.L - 1, 1), 2 / sc.E], dtype=np.float32)
        self.observation_space = gym.spaces.Box(-1.1, 1.0, shape=(3,), dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(observation, dtype=np.float32) * self.scale - 1.0


def criterion(scenario: Scenario, objective: str) -> tuple[float, Any]:
    """The optimum's figure and a function policy → fraction of it."""
    model = Model(scenario)
    if objective == "discounted":
        best = exact_figures(scenario, solve_discounted(model).policy).value_start
        return best, lambda actions: exact_figures(scenario, actions).value_start / best
    gain = solve_average(model).gain
    return gain, lambda actions: exact_figures(scenario, actions).gain / gain


def sb3_greedy_table(model: Any, scenario: Scenario) -> IntArray:
    import torch

    inputs = d3ql.decision_state_inputs(scenario)
    with torch.no_grad():
        q = model.q_net(torch.from_numpy(inputs))
    actions = np.zeros((scenario.G, scenario.E + 1), dtype=np.int64)
    actions[:, 1:] = q.argmax(dim=1).numpy().reshape(scenario.G, scenario.E)
    return actions


ZOO = {  # RL-Zoo's tuned DQN for MountainCar-v0 (rl-baselines3-zoo, hyperparams/dqn.yml)
    "learning_rate": 4e-3, "batch_size": 128, "buffer_size": 10_000, "learning_starts": 1_000,
    "target_update_interval": 5_000, "train_freq": 16, "gradient_steps": 8,
    "exploration_fraction": 0.2, "exploration_final_eps": 0.07, "policy_kwargs": {"net_arch": [256, 256]},
}


def sb3_settings(setting: str, objective: str, config: d3ql.D3QLConfig, scenario: Scenario) -> dict[str, Any]:
    gamma = config.average_gamma if objective == "average" else scenario.gamma
    if setting == "zoo":
        return {**ZOO, "gamma": gamma}
    updates = config.average_updates_per_iteration if objective == "average" else config.updates_per_iteration
    return {
        "learning_rate": config.learning_rate, "buffer_size": config.buffer_size,
        "learning_starts": config.learning_starts, "batch_size": config.batch_size, "gamma": gamma,
        "train_freq": config.n_envs, "gradient_steps": updates,
        "target_update_interval": config.target_update_interval,
        "exploration_fraction": config.exploration_fraction, "exploration_final_eps": config.epsilon_end,
        "policy_kwargs": {"net_arch": [config.hidden, config.hidden]},
    }


def held_within(curve: list[tuple[int, float, float]]) -> tuple[int, float] | None:
    """(steps, training seconds) of the first evaluation from which every later one is ≥ 99%."""
    reached = None
    for steps, fraction, seconds in curve:
        reached = (reached or (steps, seconds)) if fraction >= 0.99 else None
    return reached


def run_sb3(scenario: Scenario, objective: str, seed: int, steps: int, eval_every: int,
            settings: dict[str, Any]) -> dict[str, Any]:
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    _, fraction = criterion(scenario, objective)
    env = ScaledObservation(FastOrSlowEnv(scenario, max_episode_slots=10**9))
    model = DQN("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **settings)
    curve: list[tuple[int, float, float]] = []
    clock = {"started": 0.0, "eval": 0.0}

    class Evaluate(BaseCallback):  # type: ignore[misc]
        def _on_training_start(self) -> None:
            clock["started"] = time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                t0 = time.perf_counter()
                f = fraction(sb3_greedy_table(self.model, scenario))
                curve.append((self.num_timesteps, f, t0 - clock["started"] - clock["eval"]))
                clock["eval"] += time.perf_counter() - t0
            return True

    model.learn(total_timesteps=steps, callback=Evaluate())
    seconds = time.perf_counter() - clock["started"] - clock["eval"]
    return {"reached": held_within(curve), "steps_per_second": steps / seconds, "final": curve[-1][1]}


def run_d3ql(scenario: Scenario, objective: str, seed: int, steps: int, eval_every: int,
             config: d3ql.D3QLConfig) -> dict[str, Any]:
    _, fraction = criterion(scenario, objective)
    curve: list[tuple[int, float, float]] = []
    clock = {"eval": 0.0}
    started = time.perf_counter()

    def check(progress: d3ql.Progress) -> None:
        t0 = time.perf_counter()
        curve.append((progress.steps, fraction(progress.actions), t0 - started - clock["eval"]))
        clock["eval"] += time.perf_counter() - t0

    result = d3ql.train(scenario, steps, seed, config, report_every=eval_every, on_progress=check)
    training_seconds = result.seconds - clock["eval"]
    return {"reached": held_within(curve), "steps_per_second": result.steps / training_seconds,
            "final": curve[-1][1]}


def summarize(name: str, runs: list[dict[str, Any]]) -> tuple[float | None, float | None]:
    reached = [r["reached"] for r in runs if r["reached"] is not None]
    speed = statistics.median(r["steps_per_second"] for r in runs)
    finals = ", ".join(f"{r['final']:.4f}" for r in runs)
    if not reached:
        print(f"  {name:<10} never within 1% and held ({len(runs)} seeds); {speed:,.0f} env steps/s; "
              f"final {finals}", flush=True)
        return None, None
    steps = statistics.median(s for s, _ in reached)
    seconds = statistics.median(t for _, t in reached)
    print(f"  {name:<10} within 1% and held in {len(reached)}/{len(runs)} seeds: median {steps:,.0f} env "
          f"steps, {seconds:.1f} s of training; {speed:,.0f} env steps/s; final fractions {finals}",
          flush=True)
    return steps, seconds


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--objective", choices=["discounted", "average"], default="discounted")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--sb3-steps", type=int, default=100_000)
    parser.add_argument("--d3ql-steps", type=int, default=50_000)
    parser.add_argument("--eval-every", type=int, default=2_000)
    parser.add_argument("--settings", nargs="+", choices=["matched", "zoo"], default=["matched", "zoo"])
    args = parser.parse_args()
    scenario = load(args.scenario)
    config = d3ql.D3QLConfig(objective=args.objective)
    best, _ = criterion(scenario, args.objective)
    print(f"{scenario.name}, {args.objective} objective, optimum {best:.4f}; {args.seeds} seeds")
    d3ql_runs = [run_d3ql(scenario, args.objective, s, args.d3ql_steps, args.eval_every, config)
                 for s in range(args.seeds)]
    _, d3ql_seconds = summarize("d3ql", d3ql_runs)
    for setting in args.settings:
        settings = sb3_settings(setting, args.objective, config, scenario)
        sb3_runs = [run_sb3(scenario, args.objective, s, args.sb3_steps, args.eval_every, settings)
                    for s in range(args.seeds)]
        _, sb3_seconds = summarize(f"sb3-{setting}", sb3_runs)
        if d3ql_seconds and sb3_seconds:
            ratio = sb3_seconds / d3ql_seconds
            print(f"  wall time to within 1% (held): SB3 {setting} / D3QL = {ratio:.1f}x")


if __name__ == "__main__":
    main()
