"""Exact solver time and memory: `paper` for both objectives, then worlds growing to ~1M states.

    .venv/bin/python bench/solver.py [--repeats 5] [--factors 1 2 4 8 13] [--world flight|paper]

A world of factor f is `paper` with 4f cells (p repeated) and a battery of 120f units, so about
5760·f² states. Each size is solved in a fresh subprocess so that its peak memory (max RSS) is its
own; times are medians over the repeats (the first solve, which builds the model's arrays, is
counted too). It first times `exact_figures` (what learners call often) on paper, and both solves on
paper in both worlds (docs/flight-world.md: what the flight world costs over the paper's); the grown
worlds are solved in `--world` (default flight).
Goals (issue 2): paper under 1 s for both objectives; ~1M states under 60 s and 2 GB. Issue 9: the
flight world of paper under 1 s.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from argparse import RawDescriptionHelpFormatter as Raw
from typing import Any

from policies.exact.evaluation import exact_figures
from policies.exact.solver import solve_average, solve_discounted
from policies.world.model import WORLDS, Model, World
from policies.world.scenario import Scenario, from_dict, load


def grown(factor: int) -> Scenario:
    d = load("paper").to_dict()
    d["name"] = f"paper-x{factor}"
    d["route"]["cells"] = 4 * factor
    d["iot"]["p"] = d["iot"]["p"] * factor
    d["iot"]["nodes_per_cell"] = d["iot"]["nodes_per_cell"] * factor
    d["uav"]["battery_units"] = 120 * factor
    del d["flight"]  # the default square of the right length
    return from_dict(d, source=f"paper x{factor}")


def measure(factor: int, repeats: int, world: World,
            scenario: Scenario | None = None) -> dict[str, Any]:
    scenario = scenario or grown(factor)
    out: dict[str, Any] = {"factor": factor, "states": Model(scenario, world).n_states}
    for objective in ("discounted", "average"):
        times, iterations, gain = [], 0, 0.0
        for _ in range(repeats):
            # Fresh: its cached arrays are part of the cost (the time away is cached per scenario).
            model = Model(scenario, world)
            start = time.perf_counter()
            if objective == "discounted":
                d = solve_discounted(model)
                policy, iterations = d.policy, d.iterations
            else:
                a = solve_average(model)
                policy, iterations = a.policy, a.iterations
            times.append(time.perf_counter() - start)
            gain = exact_figures(scenario, policy, world).gain
        out[objective] = {"median_s": statistics.median(times), "min_s": min(times),
                          "iterations": iterations, "gain": gain}
    out["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=Raw)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--factors", type=int, nargs="+", default=[1, 2, 4, 8, 13])
    parser.add_argument("--world", choices=WORLDS, default="flight")
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one is not None:
        print(json.dumps(measure(args.one, args.repeats, args.world)))
        return
    paper = load("paper")
    for world in WORLDS:
        policy = solve_average(Model(paper, world)).policy
        times = []
        for _ in range(50):
            start = time.perf_counter()
            exact_figures(paper, policy, world)
            times.append(time.perf_counter() - start)
        r = measure(1, args.repeats, world, paper)
        d, a = r["discounted"], r["average"]
        print(f"paper, {world} world: {r['states']:,} states; discounted {d['median_s']:.3f} s, "
              f"average {a['median_s']:.3f} s (medians of {args.repeats}), gain {a['gain']:.4f}; "
              f"exact_figures median {statistics.median(times) * 1e3:.2f} ms over 50 calls")
    print(f"grown worlds, {args.world} world:")
    print(f"{'states':>10} {'discounted s':>13} {'its':>4} {'average s':>10} {'its':>4} "
          f"{'max RSS MB':>11}  gain (avg)")
    for factor in args.factors:
        repeats = args.repeats if factor <= 4 else max(1, min(args.repeats, 3))
        run = subprocess.run(
            [sys.executable, __file__, "--one", str(factor), "--repeats", str(repeats),
             "--world", args.world],
            capture_output=True, text=True, check=True,
        )
        r = json.loads(run.stdout)
        d, a = r["discounted"], r["average"]
        print(f"{r['states']:>10,} {d['median_s']:>13.3f} {d['iterations']:>4} {a['median_s']:>10.3f} "
              f"{a['iterations']:>4} {r['max_rss_mb']:>11.0f}  {a['gain']:.4f}", flush=True)


if __name__ == "__main__":
    main()
