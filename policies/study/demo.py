"""A scenario's policies side by side: the exact optima, every fixed speed and a short Q-learning run.

`python -m policies.study.demo [--scenario S] [--qlearning-steps N]` (the flight demo is `companion
demo`, which `scripts/demo` runs). It solves the scenario for both objectives, evaluates every fixed
speed and a short Q-learning run exactly, and prints one table: gain, throughput and energy per slot
from the start state, the discounted start value, and the gain as a fraction of the gain-optimal
policy's.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import Figures, exact_figures, model_of
from policies.exact.solver import solve_average, solve_discounted
from policies.learn.qlearning import QLearningConfig, train
from policies.world.model import PAPER
from policies.world.scenario import ScenarioError, load


def comparison_table(rows: list[tuple[str, Figures]], optimum_gain: float) -> str:
    header = (
        f"{'policy':<36} {'gain':>9} {'throughput':>11} {'energy/slot':>12} {'value_start':>12} "
        f"{'of optimum':>11}"
    )
    lines = [header, "-" * len(header)]
    for name, f in rows:
        lines.append(
            f"{name:<36} {f.gain:9.4f} {f.throughput:11.4f} {f.energy_per_slot:12.4f} "
            f"{f.value_start:12.3f} {f.gain / optimum_gain:10.1%}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m policies.study.demo", description=__doc__)
    parser.add_argument("--scenario", default="paper", help="scenario file or shipped name (default: paper)")
    parser.add_argument("--qlearning-steps", type=int, default=2_000_000, help="default: 2000000")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    try:
        scenario = load(args.scenario)
    except ScenarioError as exc:
        print(f"demo: error: {exc}", file=sys.stderr)
        return 2
    model = model_of(scenario, PAPER)
    print(
        f"scenario {scenario.name}: {scenario.N} cells × {scenario.L} locations, {scenario.A} speeds, "
        f"battery {scenario.E} units, mean charging time z = {scenario.z:g} slots, γ = {scenario.gamma:g} "
        f"({model.n_states} states)"
    )

    t = time.perf_counter()
    avg = solve_average(model)
    t_avg = time.perf_counter() - t
    t = time.perf_counter()
    disc = solve_discounted(model)
    t_disc = time.perf_counter() - t
    print(f"solved: average reward in {t_avg:.3f} s ({avg.iterations} iterations), "
          f"discounted in {t_disc:.3f} s ({disc.iterations} iterations)")

    rows = [
        ("exact optimum, average reward", exact_figures(scenario, avg.policy, PAPER)),
        (f"exact optimum, discounted γ={disc.gamma:g}", exact_figures(scenario, disc.policy, PAPER)),
    ]
    rows += [(f"fixed speed {level} ({scenario.uav.speeds_mps[level]:g} m/s)",
              exact_figures(scenario, fixed_speed(scenario, level), PAPER)) for level in range(scenario.A)]

    config = QLearningConfig()
    q = train(scenario, args.qlearning_steps, args.seed, config, progress=not args.no_progress, world=PAPER)
    rows.append((f"Q-learning, {q.steps:,} steps, seed {args.seed}",
                 exact_figures(scenario, q.policy, PAPER)))
    print(f"Q-learning: {q.steps} steps in {q.seconds:.1f} s ({q.steps / q.seconds:,.0f} steps/s, "
          f"{q.updates / q.seconds:,.0f} updates/s), lr {config.lr} {config.lr_schedule}, "
          f"ε {config.epsilon_start}→{config.epsilon_end}, {config.envs} UAVs at once")
    print()
    print(comparison_table(rows, avg.gain))
    print()
    print("gain, throughput (packets/slot), energy/slot: exact long-run figures from the start state (0, E);")
    print("value_start: exact discounted value of (0, E) with the scenario's γ.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
