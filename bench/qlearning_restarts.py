"""Tabular Q-learning's start-state value with and without restarts at (0, E), by variant.

    .venv/bin/python bench/qlearning_restarts.py [--scenario six-cell[-SEED]|paper|FILE] [--seeds 5]
                                                 [--steps 1000000] [--variants default no-restarts ...]

For each variant, the greedy policy's exact discounted value at (0, E) ÷ the optimal one after
`--steps` environment steps, per seed, with the IQM, and the share of decision-state updates that
fell on the start state's chain (the states reachable from (0, E) within its first battery).
`six-cell` is `policies.study.generated.six_cell(0)` (`six-cell-1`: `six_cell(1)`), the held-out
world of issue 14.
Variants (each changes one thing from the defaults of `QLearningConfig`):
- default: staggered restarts every 1,000 slots, duplicates compounded, q_init = Ω / (1 − γ);
- no-restarts: restart_every = 0;  sync-restarts: restart_stagger = False;
- averaged-duplicates: k visits of a pair in one step averaged into one update (the old rule);
- q0: q_init = 0;  qmax: q_init = the largest slot reward / (1 − γ) (fully optimistic);
- old: no restarts, averaged duplicates, q_init = 0 (the code before issue 14).
"""

from __future__ import annotations

import argparse
import dataclasses
from argparse import RawDescriptionHelpFormatter as Raw
from typing import Any

import numpy as np
from numpy.typing import NDArray

from policies.exact.evaluation import exact_figures
from policies.exact.solver import solve_discounted
from policies.learn import qlearning
from policies.study.generated import six_cell
from policies.study.seed_statistics import iqm
from policies.world.model import Model
from policies.world.scenario import Scenario, load


def averaged_update(q_flat: NDArray[Any], visits: NDArray[Any], pair: NDArray[Any], target: NDArray[Any],
                    config: qlearning.QLearningConfig) -> int:
    """The rule before issue 14: the k temporal differences of a pair averaged into one β-step."""
    unique, inverse, counts = np.unique(pair, return_inverse=True, return_counts=True)
    td = np.bincount(inverse, weights=target - q_flat[pair], minlength=len(unique)) / counts
    q_flat[unique] += config.lr * td
    visits[unique] += counts
    return len(unique)


def variants(scenario: Scenario) -> dict[str, tuple[qlearning.QLearningConfig, bool]]:
    base = qlearning.QLearningConfig()
    rw = scenario.reward
    top = (rw.omega + rw.w1 * max(scenario.iot.nodes_per_cell) - rw.w2 * min(scenario.uav.energy_cost))
    r = dataclasses.replace
    return {
        "default": (base, False),
        "no-restarts": (r(base, restart_every=0), False),
        "sync-restarts": (r(base, restart_stagger=False), False),
        "averaged-duplicates": (base, True),
        "q0": (r(base, q_init=0.0), False),
        "qmax": (r(base, q_init=top / (1 - scenario.gamma)), False),
        "no-restarts-q0": (r(base, restart_every=0, q_init=0.0), False),
        "old": (r(base, restart_every=0, q_init=0.0), True),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=Raw)
    parser.add_argument("--scenario", default="six-cell")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--variants", nargs="+", default=["default", "no-restarts", "sync-restarts",
                                                           "averaged-duplicates", "q0", "old"])
    args = parser.parse_args()
    name = args.scenario
    scenario = six_cell(int(name.split("-")[2]) if name.count("-") == 2 else 0) if name.startswith(
        "six-cell") else load(name)
    best = exact_figures(scenario, solve_discounted(Model(scenario)).policy).value_start
    table = variants(scenario)
    print(f"{scenario.name}: optimal value at (0, E) {best:.3f}; {args.seeds} seeds x {args.steps:,} steps")
    original = qlearning._update
    for name in args.variants:
        config, averaged = table[name]
        qlearning._update = averaged_update if averaged else original  # type: ignore[assignment]
        fractions = []
        for seed in range(args.seeds):
            result = qlearning.train(scenario, args.steps, seed, config, progress=False)
            fractions.append(exact_figures(scenario, result.policy).value_start / best)
        qlearning._update = original  # type: ignore[assignment]
        runs = " ".join(f"{f:.3f}" for f in fractions)
        print(f"  {name:<20} IQM {iqm(fractions):.3f}  min {min(fractions):.3f}  seeds {runs}", flush=True)


if __name__ == "__main__":
    main()
