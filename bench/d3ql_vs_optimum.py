"""D3QL after the paper's budget (5·10^4 steps) against the exact optima, on `paper` at several z.

    .venv/bin/python bench/d3ql_vs_optimum.py [--seeds 5] [--steps 50000] [--z 5 10 20 30] [--json FILE]

For each mean charging time z, printed as fractions of the exact optimum (IQM over the seeds, with
a 95% bootstrap interval):
- with the paper's γ (discounted objective): the greedy policy's exact discounted value at the
  start state (0, E) ÷ the optimal one;
- with the average-reward mode: the greedy policy's exact gain ÷ the optimal gain;
and beside them the same fractions for the fixed speeds, the γ = 0.9 optimum (what the paper's
objective reaches at best, judged by gain) and tabular Q-learning after the same budget.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import exact_figures
from policies.exact.solver import solve_average, solve_discounted
from policies.learn import d3ql, qlearning
from policies.study.seed_statistics import bootstrap_iqm
from policies.world.model import Model
from policies.world.scenario import load


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--z", type=float, nargs="+", default=[5.0, 10.0, 20.0, 30.0])
    parser.add_argument("--json", type=Path, help="also write every figure to this file")
    args = parser.parse_args()

    base = load(args.scenario)
    report: list[dict[str, Any]] = []
    for z in args.z:
        world = base.with_charging_time(z)
        model = Model(world)
        best_value = exact_figures(world, solve_discounted(model).policy).value_start
        discounted_optimum = exact_figures(world, solve_discounted(model).policy)
        best_gain = solve_average(model).gain
        row: dict[str, Any] = {"z": z, "optimal_value_start": best_value, "optimal_gain": best_gain}
        for level in range(world.A):
            f = exact_figures(world, fixed_speed(world, level))
            row[f"fixed{level}"] = {"value": f.value_start / best_value, "gain": f.gain / best_gain}
        row["gamma0.9_optimum"] = {"value": 1.0, "gain": discounted_optimum.gain / best_gain}

        runs: dict[str, list[dict[str, float]]] = {"d3ql_discounted": [], "d3ql_average": [], "qlearning": []}
        for seed in range(args.seeds):
            for objective in ("discounted", "average"):
                result = d3ql.train(world, args.steps, seed, d3ql.D3QLConfig(objective=objective))
                f = exact_figures(world, result.actions)
                runs[f"d3ql_{objective}"].append({
                    "value": f.value_start / best_value,
                    "gain": f.gain / best_gain,
                    "steps_per_second": result.steps / result.seconds,
                })
            q = qlearning.train(world, args.steps, seed, progress=False)
            f = exact_figures(world, q.policy)
            runs["qlearning"].append({"value": f.value_start / best_value, "gain": f.gain / best_gain})
        for name, values in runs.items():
            row[name] = {key: bootstrap_iqm([v[key] for v in values]).__dict__ for key in values[0]}
            row[name]["runs"] = values
        report.append(row)
        print_row(row)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


def print_row(row: dict[str, Any]) -> None:
    z = row["z"]
    print(f"\nz = {z:g}: optimal value at start {row['optimal_value_start']:.3f}, optimal gain "
          f"{row['optimal_gain']:.4f}   (fractions of the optimum; IQM [95% CI] over seeds)")
    print(f"  {'policy':<22} {'value_start (γ=0.9)':>30} {'gain':>30}")
    for name in ("d3ql_discounted", "d3ql_average", "qlearning"):
        r = row[name]
        print(f"  {name:<22} {fmt(r['value']):>30} {fmt(r['gain']):>30}")
    for name in ("gamma0.9_optimum", "fixed0", "fixed1", "fixed2"):
        if name in row:
            print(f"  {name:<22} {row[name]['value']:>30.4f} {row[name]['gain']:>30.4f}")
    for key in ("d3ql_discounted", "d3ql_average"):
        speeds = sorted(v["steps_per_second"] for v in row[key]["runs"])
        print(f"  {key} env steps/s: median {speeds[len(speeds) // 2]:,.0f}")


def fmt(estimate: dict[str, float]) -> str:
    return f"{estimate['iqm']:.4f} [{estimate['ci_low']:.4f}, {estimate['ci_high']:.4f}]"


if __name__ == "__main__":
    started = time.perf_counter()
    main()
    print(f"\n(took {time.perf_counter() - started:.0f} s)")
