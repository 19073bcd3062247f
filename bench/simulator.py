"""Batched simulator throughput: environment steps per second on `paper`, by batch size.

    .venv/bin/python bench/simulator.py [--repeats 5] [--seconds 0.5]

Each figure is the median over the repeats of (batch size × slots stepped) ÷ wall time, stepping
under a fixed-speed policy table (`step_policy`). Goal (issue 2): at least 1 million environment
steps per second on this 2-core machine.
"""

from __future__ import annotations

import argparse
import statistics
import time
from argparse import RawDescriptionHelpFormatter as Raw

from policies.exact.baselines import fixed_speed
from policies.world.scenario import load
from policies.world.simulator import BatchSimulator


def steps_per_second(n: int, seconds: float) -> float:
    scenario = load("paper")
    sim = BatchSimulator(scenario, n=n, seed=0)
    policy = fixed_speed(scenario, 1)
    for _ in range(20):  # spread the batch over the route and the charging station
        sim.step_policy(policy)
    slots = 0
    start = time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        for _ in range(10):
            sim.step_policy(policy)
        slots += 10
    return n * slots / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=Raw)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=0.5)
    args = parser.parse_args()
    print(f"{'batch':>8} {'env steps/s (median)':>22} {'min':>14} {'max':>14}")
    for n in (1, 16, 256, 4096, 16384, 65536):
        runs = [steps_per_second(n, args.seconds) for _ in range(args.repeats)]
        print(f"{n:>8} {statistics.median(runs):>22,.0f} {min(runs):>14,.0f} {max(runs):>14,.0f}", flush=True)


if __name__ == "__main__":
    main()
