"""Which exploration rule the adaptive companion uses: measured in the model world (docs/adaptive.md).

From a prior with the cells' rates rotated, each rule flies CYCLES battery cycles of the true world
(`policies.adapt.ModelFlight`), re-planning exactly at each charge, over SEEDS seeds. Printed per
scenario and rule: median cycles until every later table is within 1% of the true optimum (exact),
the mean over cycles 1.. of (exact gain of the table flown / optimum), the worst final ratio, the
worst final p error, and the realized reward per slot (mean over seeds; common seeds across rules).

    python bench/exploration.py --seeds 20 --cycles 12
"""

from __future__ import annotations

import argparse
import statistics

from policies.adapt import RULES, rotated_rates
from policies.study.exploration import median_cycles, run_rule
from policies.world.scenario import load

SCENARIOS = ("paper", "bench/scenarios/rect5.toml", "bench/scenarios/six6.toml")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--cycles", type=int, default=12)
    parser.add_argument("--scenario", action="append",
                        help="scenario (repeatable; default: paper, rect5, six6)")
    parser.add_argument("--replan-every", type=int, action="append", default=[], metavar="SLOTS",
                        help="also measure certainty equivalence re-planning every SLOTS route slots")
    args = parser.parse_args()
    print("| scenario | rule | median cycles to 1% | never | mean ratio, cycles 1.. | worst final ratio "
          "| worst final p error | realized per slot |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in args.scenario or SCENARIOS:
        true = load(name)
        prior = rotated_rates(true)
        variants = [(rule, None) for rule in RULES] + [("certainty", n) for n in args.replan_every]
        for rule, every in variants:
            runs = [run_rule(true, prior, rule, seed, args.cycles, replan_every=every)
                    for seed in range(args.seeds)]
            label = rule if every is None else f"{rule}, also every {every} slots"
            med = median_cycles(runs)
            never = sum(r.cycles_to_1pct is None for r in runs)
            mean_ratio = statistics.fmean(x for r in runs for x in r.ratio_per_cycle[1:])
            worst = min(r.final_ratio for r in runs)
            err = max(r.max_p_error for r in runs)
            realized = statistics.fmean(r.realized_per_slot for r in runs)
            print(f"| {true.name} | {label} | {'-' if med is None else med} | {never}/{len(runs)} "
                  f"| {mean_ratio:.4f} | {worst:.4f} | {err:.3f} | {realized:.3f} |", flush=True)


if __name__ == "__main__":
    main()
