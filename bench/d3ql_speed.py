"""D3QL's training speed in env steps/s, both modes, as the median of several runs.

    .venv/bin/python bench/d3ql_speed.py [--scenario paper] [--steps 50000] [--runs 5]
                                         [--objectives discounted average] [--world flight|paper]
                                         [--set KEY=VALUE ...]

Each run trains D3QL with its defaults (one torch thread, `D3QLConfig.torch_threads`) for `--steps`
environment steps from seed 0 and times the training loop (`TrainResult.seconds`: simulation,
action selection, replay and gradient steps; not the exact evaluation). Printed per mode: every
run's env steps/s, the median and the run's gradient steps per environment step, so a speed is
always read beside how much learning it buys. The goal of issue 14 is ≥ 5,000 env steps/s in both
modes. The machine is shared: run it with `nice -n 10` and read the median, not the best run.
"""

from __future__ import annotations

import argparse
import ast
import statistics
import time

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


if __name__ == "__main__":
    started = time.perf_counter()
    main()
    print(f"(took {time.perf_counter() - started:.0f} s)")
