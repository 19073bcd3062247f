"""From one wrong prior (the cells' rates rotated): the prior's optimum, D3QL trained on the prior,
and the adaptive companion's re-planning, flown the same way with common random numbers.

    python bench/adaptive_vs_d3ql.py --seeds 10 --cycles 12            # the model world (fast)

The model world (`policies.adapt.ModelFlight`) is the paper's: everything here is solved, trained and
judged in `PAPER`.

(a) `prior-optimum`: the exact average-reward optimum of the prior, flown throughout;
(b) `d3ql-prior`: D3QL (average mode, 5·10⁴ steps, seed 0) trained offline on the prior, flown throughout;
(c) `adaptive`: the prior's optimum first, then the exact optimum of the believed world re-solved at
    each charge from the flight's own estimates (certainty equivalence; docs/adaptive.md).

Printed: per battery cycle, the realized reward per slot of each (mean over seeds) and the exact
gain in the true world of the table flown in that cycle ÷ the true optimum; then per policy the
cycles it needs to come within 1% of the true optimum's prediction (median over seeds; "never"
when it does not within the cycles flown), and the realized gain over all cycles with its 95%
interval from battery cycles (renewal-reward, `policies.study.renewal_reward`).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from policies.adapt import ModelFlight, exact_gain, replan, rotated_rates, solve_optimum
from policies.estimate import FlightEstimator
from policies.study.exploration import cycles_to_within
from policies.world.model import PAPER, IntArray, World
from policies.world.scenario import Scenario, load

SCENARIOS = ("paper", "bench/scenarios/rect5.toml", "bench/scenarios/six6.toml")
D3QL_STEPS = 50_000


def d3ql_table(prior: Scenario, cache: Path, world: World = PAPER) -> IntArray:
    suffix = "" if world == PAPER else f"-{world}"  # the paper world's tables were cached unsuffixed
    path = cache / f"{prior.name}-{prior.fingerprint()[:12]}-d3ql{suffix}.npy"
    if path.exists():
        table: IntArray = np.load(path)
        return table
    from policies.learn.d3ql import train
    from policies.learn.d3ql_config import D3QLConfig

    started = time.perf_counter()
    result = train(prior, D3QL_STEPS, 0, D3QLConfig(objective="average"), world=world)
    print(f"  (D3QL on {prior.name}: {time.perf_counter() - started:.0f} s)", flush=True)
    cache.mkdir(parents=True, exist_ok=True)
    np.save(path, result.actions)
    return result.actions


def fly(true: Scenario, prior: Scenario, fixed: IntArray | None, seed: int, cycles: int
        ) -> tuple[list[float], list[float], list[tuple[float, int]]]:
    """Per cycle: the exact ratio of the table flown, its realized reward per slot; (reward, slots) each."""
    optimum = exact_gain(true, solve_optimum(true, PAPER), PAPER)
    flight = ModelFlight(true, seed)
    estimator = FlightEstimator(prior, world=PAPER)
    actions = fixed if fixed is not None else replan(prior, estimator, world=PAPER).actions
    ratios, realized, pairs = [], [], []
    for _ in range(cycles):
        ratios.append(exact_gain(true, actions, PAPER) / optimum)
        cycle = flight.fly_cycle(actions)
        realized.append(cycle.reward / cycle.slots)
        pairs.append((cycle.reward, cycle.slots))
        if fixed is None:
            estimator.observe_all(cycle.records)
            actions = replan(prior, estimator, world=PAPER).actions
    return ratios, realized, pairs


def ratio_ci(pairs: list[tuple[float, int]]) -> tuple[float, float, float]:
    """Σ reward / Σ slots over battery cycles, with a delta-method 95% interval (normal)."""
    y = np.array([p[0] for p in pairs])
    t = np.array([p[1] for p in pairs], dtype=float)
    r = y.sum() / t.sum()
    n = len(y)
    resid = y - r * t
    half = 1.96 * float(np.sqrt((resid**2).sum() / (n - 1) / n)) / float(t.mean())
    return float(r), float(r - half), float(r + half)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--cycles", type=int, default=12)
    parser.add_argument("--scenario", action="append",
                        help="true world (repeatable; default paper, rect5, six6)")
    parser.add_argument("--cache", type=Path, default=Path("out/bench-adaptive"),
                        help="D3QL tables trained here")
    args = parser.parse_args()
    for name in args.scenario or SCENARIOS:
        true = load(name)
        prior = rotated_rates(true)
        optimum = exact_gain(true, solve_optimum(true, PAPER), PAPER)
        tables: dict[str, IntArray | None] = {"prior-optimum": solve_optimum(prior, PAPER),
                                              "d3ql-prior": d3ql_table(prior, args.cache), "adaptive": None}
        runs = {k: [fly(true, prior, table, seed, args.cycles) for seed in range(args.seeds)]
                for k, table in tables.items()}
        print(f"\n### {true.name}: true optimum {optimum:.4f} per slot; prior = rates rotated by one cell\n")
        print("| cycle | " + " | ".join(f"{k}: realized / exact ratio" for k in runs) + " |")
        print("| --- |" + " --- |" * len(runs))
        for c in range(args.cycles):
            cells = [f"{statistics.fmean(r[1][c] for r in rs):.3f} / "
                     f"{statistics.fmean(r[0][c] for r in rs):.4f}" for rs in runs.values()]
            print(f"| {c + 1} | " + " | ".join(cells) + " |")
        print("\n| policy | cycles flown before within 1% (median) | never | "
              "realized per slot [95% CI], all cycles and seeds |")
        print("| --- | --- | --- | --- |")
        for k, rs in runs.items():
            reached = [cycles_to_within(tuple(r[0])) for r in rs]
            never = sum(x is None for x in reached)
            med = statistics.median(x if x is not None else 10**9 for x in reached)
            r, lo, hi = ratio_ci([p for run in rs for p in run[2]])
            shown = "never" if med >= 10**9 else f"{med:g}"
            print(f"| {k} | {shown} | {never}/{len(rs)} | {r:.3f} [{lo:.3f}, {hi:.3f}] |", flush=True)


if __name__ == "__main__":
    main()
