"""Stable-Baselines3's DQN against this D3QL on `paper`: steps and wall time to within 1% of the optimum.

    .venv/bin/pip install -e '.[bench]'     # stable-baselines3 (torch stays the installed 2.13.0)
    .venv/bin/python bench/d3ql_vs_sb3.py [--seeds 3] [--objective discounted|average]
                                          [--sb3-steps 100000] [--d3ql-steps 50000] [--eval-every 2000]

Both learners fly the same world. SB3's DQN is trained on the foundation's Gymnasium environment
(`policies.world.gym_env.FastOrSlowEnv`, one slot a step) with the observation scaled to [−1, 1] as
D3QL's is, the same two hidden layers of 128, the same batch size, step size, replay capacity,
target interval and ε schedule shape, and γ of the objective (the scenario's 0.9, or 0.99 for the
average objective); SB3's own default of one gradient step every 4 environment steps (D3QL takes
one every 8: one per iteration of its 8 environments). Its greedy policy is read off its
Q-network on every decision state and evaluated exactly, like D3QL's.

"Within 1%": discounted objective, the greedy policy's exact value at the start state is at least
99% of the optimal one; average objective, its exact gain at least 99% of the optimal gain. The
learners are evaluated every `--eval-every` environment steps; wall time counts training only
(the exact evaluations are timed apart and left out for both). Printed: the median over seeds of
the environment steps and seconds at the first evaluation within 1%, the training throughput in
environment steps per second, and the ratio of the wall times.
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


def run_sb3(scenario: Scenario, objective: str, seed: int, steps: int, eval_every: int,
            config: d3ql.D3QLConfig) -> dict[str, Any]:
    import torch
    from stable_baselines3 import DQN

    torch.set_num_threads(1)
    _, fraction = criterion(scenario, objective)
    env = ScaledObservation(FastOrSlowEnv(scenario, max_episode_slots=10**9))
    model = DQN(
        "MlpPolicy", env, seed=seed, device="cpu", verbose=0,
        learning_rate=config.learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size,
        gamma=config.average_gamma if objective == "average" else scenario.gamma,
        train_freq=4, gradient_steps=1, target_update_interval=config.target_update_interval,
        exploration_fraction=config.exploration_fraction, exploration_final_eps=config.epsilon_end,
        policy_kwargs={"net_arch": [config.hidden, config.hidden]},
    )
    trained, seconds, reached = 0, 0.0, None
    curve = []
    while trained < steps:
        started = time.perf_counter()
        model.learn(total_timesteps=eval_every, reset_num_timesteps=False)
        seconds += time.perf_counter() - started
        trained += eval_every
        f = fraction(sb3_greedy_table(model, scenario))
        curve.append((trained, f))
        if reached is None and f >= 0.99:
            reached = (trained, seconds)
    return {"reached": reached, "steps_per_second": trained / seconds, "final": curve[-1][1]}


def run_d3ql(scenario: Scenario, objective: str, seed: int, steps: int, eval_every: int,
             config: d3ql.D3QLConfig) -> dict[str, Any]:
    _, fraction = criterion(scenario, objective)
    state: dict[str, Any] = {"reached": None, "eval_seconds": 0.0, "final": None}
    started = time.perf_counter()

    def check(progress: d3ql.Progress) -> None:
        t0 = time.perf_counter()
        f = fraction(progress.actions)
        state["final"] = f
        if state["reached"] is None and f >= 0.99:
            state["reached"] = (progress.steps, t0 - started - state["eval_seconds"])
        state["eval_seconds"] += time.perf_counter() - t0

    result = d3ql.train(scenario, steps, seed, config, report_every=eval_every, on_progress=check)
    training_seconds = result.seconds - state["eval_seconds"]
    return {"reached": state["reached"], "steps_per_second": result.steps / training_seconds,
            "final": state["final"]}


def summarize(name: str, runs: list[dict[str, Any]]) -> tuple[float | None, float | None]:
    reached = [r["reached"] for r in runs if r["reached"] is not None]
    speed = statistics.median(r["steps_per_second"] for r in runs)
    finals = ", ".join(f"{r['final']:.4f}" for r in runs)
    if not reached:
        print(f"  {name:<6} never within 1% ({len(runs)} seeds); {speed:,.0f} env steps/s; final {finals}")
        return None, None
    steps = statistics.median(s for s, _ in reached)
    seconds = statistics.median(t for _, t in reached)
    print(f"  {name:<6} within 1% in {len(reached)}/{len(runs)} seeds: median {steps:,.0f} env steps, "
          f"{seconds:.1f} s of training; {speed:,.0f} env steps/s; final fractions {finals}")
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
    args = parser.parse_args()
    scenario = load(args.scenario)
    config = d3ql.D3QLConfig(objective=args.objective)
    best, _ = criterion(scenario, args.objective)
    print(f"{scenario.name}, {args.objective} objective, optimum {best:.4f}; {args.seeds} seeds")
    d3ql_runs = [run_d3ql(scenario, args.objective, s, args.d3ql_steps, args.eval_every, config)
                 for s in range(args.seeds)]
    _, d3ql_seconds = summarize("d3ql", d3ql_runs)
    sb3_runs = [run_sb3(scenario, args.objective, s, args.sb3_steps, args.eval_every, config)
                for s in range(args.seeds)]
    _, sb3_seconds = summarize("sb3", sb3_runs)
    if d3ql_seconds and sb3_seconds:
        print(f"  wall time to within 1%: SB3 / D3QL = {sb3_seconds / d3ql_seconds:.1f}x")


if __name__ == "__main__":
    main()
