"""`policies compare --scenario S [--agents ...] [--seeds 5] [--steps N] [--json]`.

Runs every agent from seeds 0..K-1 and prints, per agent, the interquartile mean and a 95%
bootstrap interval of the exact gain, of its fraction of the optimal gain, and of the fraction of
the optimal discounted value at the start state.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from policies.commands import (
    SCENARIO_HELP,
    CommandError,
    Subparsers,
    add_world_argument,
    emit,
    load_scenario,
    options,
)
from policies.exact.evaluation import Figures
from policies.study.compare import AGENTS, compare


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("compare", help="several seeds of several agents: IQM and bootstrap CI",
                              description=__doc__)
    p.add_argument("--scenario", required=True, help=SCENARIO_HELP)
    p.add_argument("--agents", nargs="+", default=list(AGENTS), choices=list(AGENTS), metavar="AGENT",
                   help=f"agents to run (default: all of {', '.join(AGENTS)})")
    p.add_argument("--seeds", type=options.integer(1, 1000), default=5, help="seeds 0..K-1 (default 5)")
    p.add_argument("--steps", type=options.STEPS, default=50_000,
                   help="environment steps per run (default 50000)")
    p.add_argument("--charging-time", type=options.CHARGING_TIME, metavar="Z",
                   help="use this mean charging time z")
    add_world_argument(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.charging_time is not None:
        scenario = scenario.with_charging_time(args.charging_time)
    if args.seeds < 1 or args.steps < 1:
        raise CommandError("--seeds and --steps must be positive")

    def progress(agent: str, seed: int, f: Figures) -> None:
        print(f"  {agent} seed {seed}: gain {f.gain:.4f}", file=sys.stderr)

    optima, summaries = compare(scenario, args.agents, range(args.seeds), args.steps, on_run=progress,
                                world=args.world)
    if args.json:
        result: dict[str, Any] = {"scenario": scenario.name, "world": args.world, "z": scenario.z,
                                  "steps": args.steps,
                                  "optimal_gain": optima.gain, "optimal_value_start": optima.value_start,
                                  "agents": [s.to_dict() for s in summaries]}
        emit(result, True)
        return 0
    print(f"{scenario.name} ({args.world} world, z = {scenario.z:g}), {args.steps} steps, "
          f"seeds 0..{args.seeds - 1}: "
          f"optimal gain {optima.gain:.4f}, optimal value at start {optima.value_start:.3f}")
    print(f"{'agent':<18} {'gain IQM [95% CI]':>28} {'of optimal gain':>28} {'of optimal value_start':>28}")
    for s in summaries:
        print(f"{s.agent:<18} {s.gain!s:>28} {s.gain_fraction!s:>28} {s.value_fraction!s:>28}")
    return 0
