"""Tabular Q-learning speed: environment steps and table updates per second, by batch size.

    .venv/bin/python bench/qlearning.py [--repeats 3] [--steps 1000000] [--scenario paper]

Medians over the repeats (different seeds); the exact evaluations of the learning curve
(20 per run) are included in the time, as in a real run.
"""

from __future__ import annotations

import argparse
import statistics
from argparse import RawDescriptionHelpFormatter as Raw

from policies.learn.qlearning import QLearningConfig, train
from policies.world.scenario import load


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=Raw)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--scenario", default="paper")
    args = parser.parse_args()
    scenario = load(args.scenario)
    print(f"{'envs':>6} {'steps/s':>12} {'updates/s':>12} {'gain reached':>13}")
    for envs in (16, 64, 256, 1024):
        config = QLearningConfig(envs=envs)
        runs = [train(scenario, args.steps, seed, config, progress=False) for seed in range(args.repeats)]
        steps = statistics.median(r.steps / r.seconds for r in runs)
        updates = statistics.median(r.updates / r.seconds for r in runs)
        gain = statistics.median(r.curve[-1].figures.gain for r in runs)
        print(f"{envs:>6} {steps:>12,.0f} {updates:>12,.0f} {gain:>13.4f}", flush=True)


if __name__ == "__main__":
    main()
