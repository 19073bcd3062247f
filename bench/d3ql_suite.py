"""D3QL on a suite of generated worlds no hyperparameter was tuned on: the distribution of fractions.

    .venv/bin/python bench/d3ql_suite.py [--scenarios 6] [--suite-seed 0] [--seeds 3] [--steps 50000]
                                         [--objectives discounted average] [--six-cell] [--only NAME ...]
                                         [--extra SCENARIO[:Z] ...] [--set KEY=VALUE ...] [--json FILE]
                                         [--world flight|paper]

The worlds are `policies.study.generated.suite(N, suite_seed)` (random cell counts, locations per
cell, p, nodes, speed levels, costs, battery, z, γ, Ω), plus `six_cell(0)` with `--six-cell`. For
each world and seed, D3QL trains with its defaults for `--steps` environment steps and its greedy
policy is judged exactly: discounted mode by its start value ÷ the optimal one (the world's γ),
average mode by its gain ÷ the optimal gain. Printed per world: the worst seed and the IQM of each
mode, and the training speed; then the distribution of all fractions (min, quartiles, max) and the
goal figure, **the worst seed of the worst world** (goal ≥ 0.995), with the median env steps/s.
`--set KEY=VALUE` overrides a `D3QLConfig` field (a screening run); `--only` keeps the named worlds;
`--extra paper:20` adds a scenario file or shipped scenario (with its mean charging time set to 20).
`--world` is the world trained in and judged in: the flight world by default (what the companion
flies; `policies.world.flight`), `paper` for the paper's. A world whose optimum earns nothing there
(in the flight world a battery too short to fly out and back: optimal gain 0) has
nothing to learn after the first battery and no gain to judge; it is printed as skipped, not counted.
`--ceilings` prints, without training, each world's ceiling for the average mode: the gain of the
exact optimum at the mode's discount (`average_gamma`) ÷ the optimal gain.
"""

from __future__ import annotations

import argparse
import ast
import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from policies.exact.evaluation import exact_figures
from policies.exact.solver import solve_average, solve_discounted
from policies.learn import d3ql
from policies.study.generated import six_cell, suite
from policies.study.seed_statistics import iqm
from policies.world.model import DEFAULT_WORLD, Model, World
from policies.world.scenario import Scenario, load

GOAL = 0.995


def describe(sc: Scenario) -> str:
    return (f"N={sc.N} L={sc.L} A={sc.A} k={list(sc.advance)} m={list(sc.uav.energy_cost)} E={sc.E} "
            f"z={sc.z:g} γ={sc.gamma:g} Ω={sc.reward.omega:g} K={list(sc.iot.nodes_per_cell)} "
            f"p={list(sc.iot.p)}")


def run_world(sc: Scenario, seeds: int, steps: int, objectives: list[str],
              overrides: dict[str, Any], world: World = DEFAULT_WORLD) -> dict[str, Any]:
    """Train each objective from seeds 0 … seeds − 1; a mode whose optimum is 0 here is skipped."""
    model = Model(sc, world)
    best = {"discounted": exact_figures(sc, solve_discounted(model).policy, world).value_start,
            "average": solve_average(model).gain}
    row: dict[str, Any] = {"scenario": sc.to_dict(), "world": world}
    for objective in objectives:
        if best["average"] <= 0:  # the UAV cannot come back to the route: no mode to judge
            row[objective] = None
            continue
        fractions, speeds = [], []
        for seed in range(seeds):
            config = d3ql.D3QLConfig(objective=objective).with_overrides(**overrides)  # type: ignore[arg-type]
            result = d3ql.train(sc, steps, seed, config, world=world)
            f = exact_figures(sc, result.actions, world)
            fractions.append((f.value_start if objective == "discounted" else f.gain) / best[objective])
            speeds.append(result.steps / result.seconds)
        row[objective] = {"fractions": fractions, "steps_per_second": speeds}
    return row


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--scenarios", type=int, default=6)
    parser.add_argument("--suite-seed", type=int, default=0)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--objectives", nargs="+", choices=["discounted", "average"],
                        default=["discounted", "average"])
    parser.add_argument("--six-cell", action="store_true", help="add six_cell(0) to the suite")
    parser.add_argument("--only", nargs="+", metavar="NAME")
    parser.add_argument("--extra", nargs="+", default=[], metavar="SCENARIO[:Z]")
    parser.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE")
    parser.add_argument("--ceilings", action="store_true",
                        help="only print each world's ceiling for the average mode (no training)")
    parser.add_argument("--world", choices=["flight", "paper"], default=DEFAULT_WORLD,
                        help="the world trained and judged in (default: %(default)s)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    worlds = suite(args.scenarios, args.suite_seed) + ([six_cell(0)] if args.six_cell else [])
    for item in args.extra:
        name, _, z = item.partition(":")
        world = load(name)
        worlds.append(world.with_charging_time(float(z)) if z else world)
    if args.only:
        worlds = [w for w in worlds if w.name in args.only]
    overrides = {k: ast.literal_eval(v) for k, v in (item.split("=", 1) for item in args.set)}
    if overrides:
        print(f"D3QLConfig overrides: {overrides}")
    if args.ceilings:
        gamma = d3ql.D3QLConfig().with_overrides(**overrides).average_gamma
        for sc in worlds:
            model = Model(sc, args.world)
            best_gain = solve_average(model).gain
            if best_gain <= 0:
                print(f"{sc.name}: skipped, the optimal gain is 0 in the {args.world} world; {describe(sc)}")
                continue
            ceiling = exact_figures(sc, solve_discounted(model, gamma=gamma).policy, args.world).gain
            print(f"{sc.name}: the γ = {gamma:g} optimum's gain is {ceiling / best_gain:.4f} "
                  f"of the optimal gain (the average mode's ceiling); {describe(sc)}")
        return
    rows = []
    print(f"{len(worlds)} worlds x {args.seeds} seeds x {args.steps:,} steps in the {args.world} world; "
          f"goal: worst seed of the worst world >= {GOAL}")
    for sc in worlds:
        row = run_world(sc, args.seeds, args.steps, args.objectives, overrides, args.world)
        rows.append(row)
        print(f"{sc.name}: {describe(sc)}")
        for objective in args.objectives:
            r = row[objective]
            if r is None:
                print(f"  {objective:<10} skipped: the optimal gain is 0 in the {args.world} world")
                continue
            fr = r["fractions"]
            print(f"  {objective:<10} worst {min(fr):.4f}  IQM {iqm(fr):.4f}  seeds "
                  + " ".join(f"{x:.4f}" for x in fr)
                  + f"  ({statistics.median(r['steps_per_second']):,.0f} env steps/s)", flush=True)
    print("\nsummary")
    for objective in args.objectives:
        judged = [row for row in rows if row[objective] is not None]
        if not judged:
            print(f"  {objective:<10} no world to judge")
            continue
        every = [x for row in judged for x in row[objective]["fractions"]]
        q = np.quantile(every, [0.0, 0.25, 0.5, 0.75, 1.0])
        worst_world = min(judged, key=lambda row: min(row[objective]["fractions"]))
        worst = min(worst_world[objective]["fractions"])
        speed = statistics.median(s for row in judged for s in row[objective]["steps_per_second"])
        met = "meets" if worst >= GOAL else "misses"
        print(f"  {objective:<10} fractions min {q[0]:.4f} q1 {q[1]:.4f} median {q[2]:.4f} q3 {q[3]:.4f} "
              f"max {q[4]:.4f}; worst seed of the worst world {worst:.4f} "
              f"({worst_world['scenario']['name']}) {met} {GOAL}; "
              f"{sum(x >= GOAL for x in every)}/{len(every)} runs >= {GOAL} over {len(judged)} worlds; "
              f"median {speed:,.0f} env steps/s")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    started = time.perf_counter()
    main()
    print(f"(took {time.perf_counter() - started:.0f} s)")
