"""D3QL's training speed in env steps/s, both modes, as the median of several runs.

    .venv/bin/python bench/d3ql_speed.py [--scenario paper] [--steps 50000] [--runs 5]
                                         [--objectives discounted average] [--world flight|paper]
                                         [--set KEY=VALUE ...] [--gradient-steps]

Each run trains D3QL with its defaults (one torch thread, `D3QLConfig.torch_threads`) for `--steps`
environment steps from seed 0 and times the training loop (`TrainResult.seconds`: simulation,
action selection, replay and gradient steps; not the exact evaluation). Printed per mode: every
run's env steps/s, the median and the run's gradient steps per environment step, so a speed is
always read beside how much learning it buys. The goal of issue 14 is ≥ 5,000 env steps/s in both
modes. The machine is shared: run it with `nice -n 10` and read the median, not the best run.

`--gradient-steps` also times one gradient step of D3QL (a batch of `batch_size`, the network of
`hidden`) three ways, in alternating blocks of 100 so that the machine's load falls on all alike:
the hand-written backward pass `set_squared_td_gradients` against `loss.backward()`, each
followed by the same gradient clipping and Adam step on the modules, and the training loop's
`FlatLearner` (its steps taken 8 at a time, as the average mode does, sampling included).
"""

from __future__ import annotations

import argparse
import ast
import statistics
import time

import numpy as np
import torch
from torch import nn

from policies.learn import d3ql
from policies.world.model import DEFAULT_WORLD
from policies.world.scenario import load

GOAL = 5_000.0


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--objectives", nargs="+", choices=["discounted", "average"],
                        default=["discounted", "average"])
    parser.add_argument("--world", choices=["flight", "paper"], default=DEFAULT_WORLD)
    parser.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE")
    parser.add_argument("--gradient-steps", action="store_true",
                        help="also time one gradient step, hand-written backward against autograd")
    args = parser.parse_args()
    scenario = load(args.scenario)
    overrides = {k: ast.literal_eval(v) for k, v in (item.split("=", 1) for item in args.set)}
    print(f"{args.scenario} in the {args.world} world, {args.steps:,} steps, {args.runs} runs per mode"
          + (f", overrides {overrides}" if overrides else ""))
    for objective in args.objectives:
        config = d3ql.D3QLConfig(objective=objective).with_overrides(**overrides)  # type: ignore[arg-type]
        speeds = []
        for _ in range(args.runs):
            result = d3ql.train(scenario, args.steps, 0, config, world=args.world)
            speeds.append(result.steps / result.seconds)
        median = statistics.median(speeds)
        average = objective == "average"
        updates = config.average_updates_per_iteration if average else config.updates_per_iteration
        batch = config.batch_size
        met = "meets" if median >= GOAL else "misses"
        print(f"  {objective:<10} median {median:,.0f} env steps/s ({met} {GOAL:,.0f}); runs "
              + " ".join(f"{s:,.0f}" for s in speeds)
              + f"; {updates} gradient step(s) of {batch} per {config.n_envs} env steps "
              f"({updates * batch / config.n_envs:g} sampled transitions per env step)", flush=True)
    if args.gradient_steps:
        with d3ql.flushed_denormals():  # as `d3ql.train` runs
            time_gradient_steps(d3ql.D3QLConfig().with_overrides(**overrides), scenario.A)


def time_gradient_steps(config: d3ql.D3QLConfig, n_actions: int, blocks: int = 15,
                        per_block: int = 100) -> None:
    """Median ms per gradient step, hand-written backward and autograd, in alternating blocks."""
    d3ql.seed_everything(0, config.torch_threads)
    online = d3ql.DuelingQNetwork(n_actions, config.hidden)
    target = d3ql.DuelingQNetwork(n_actions, config.hidden)
    optimizer = torch.optim.Adam(online.parameters(), lr=config.learning_rate, fused=True)
    b = config.batch_size
    s, s_next = torch.rand(b, 3) * 2 - 1, torch.rand(b, 3) * 2 - 1
    a, r = torch.randint(0, n_actions, (b,)), torch.randn(b)
    discount, span = torch.full((b,), 0.99), torch.ones(b)

    def target_values() -> torch.Tensor:
        return d3ql.double_q_target(r, discount, span, d3ql.functional_q(online.layers(), s_next)[0],
                                    d3ql.functional_q(target.layers(), s_next)[0], 0.1)

    def hand_written() -> None:
        with torch.no_grad():
            d3ql.set_squared_td_gradients(online, s, a, target_values())
        nn.utils.clip_grad_norm_(online.parameters(), config.grad_clip)
        optimizer.step()

    def autograd() -> None:
        with torch.no_grad():
            y = target_values()
        loss = ((y - online(s).gather(1, a.unsqueeze(1)).squeeze(1)) ** 2).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(online.parameters(), config.grad_clip)
        optimizer.step()

    flat_online = d3ql.DuelingQNetwork(n_actions, config.hidden)
    learner = d3ql.FlatLearner(flat_online, config)
    buffer = d3ql.ReplayBuffer(10 * b, np.random.default_rng(0))
    for _ in range(10):
        buffer.add(s.numpy(), a.numpy(), r.numpy(), discount.numpy(), span.numpy(),
                   np.zeros(b, dtype=bool), s_next.numpy())

    calls = [0]

    def flat_learner() -> None:  # every eighth call takes the last eight steps at once
        calls[0] += 1
        if calls[0] % 8 == 0:
            learner.learn(buffer, 8, 0.1, None, 0.99, config.learning_rate)

    ways = {"hand-written backward": hand_written, "autograd backward": autograd,
            "flat learner": flat_learner}
    times: dict[str, list[float]] = {name: [] for name in ways}
    for _ in range(blocks):
        for name, step in ways.items():
            started = time.perf_counter()
            for _ in range(per_block):
                step()
            times[name].append((time.perf_counter() - started) / per_block * 1e3)
    print(f"one gradient step (batch {b}, hidden {config.hidden}), median of {blocks} blocks of {per_block}: "
          + ", ".join(f"{name} {statistics.median(t):.3f} ms" for name, t in times.items()))


if __name__ == "__main__":
    started = time.perf_counter()
    main()
    print(f"(took {time.perf_counter() - started:.0f} s)")
