"""`policies evaluate (ARTIFACT | --fixed LEVEL) --scenario SCENARIO [--world W] [--monte-carlo] [--json]`.

An artifact is evaluated in the world it was made in unless `--world` names another (its table
is then judged in that world: e.g. a paper-world policy's gain as flown)."""

from __future__ import annotations

import argparse
from typing import Any

from policies.artifacts.artifact import read_artifact
from policies.commands import (
    SCENARIO_HELP,
    CommandError,
    Subparsers,
    add_world_argument,
    emit,
    load_scenario,
    options,
)
from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import exact_figures, monte_carlo
from policies.world.model import DEFAULT_WORLD, World


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
        "evaluate", help="exact figures (and Monte Carlo) of a policy", description=__doc__
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("artifact", nargs="?", metavar="ARTIFACT", help="a policy artifact directory")
    which.add_argument("--fixed", type=options.integer(0, 1000), metavar="LEVEL",
                       help="the baseline flying always at LEVEL")
    p.add_argument(
        "--scenario",
        help=f"{SCENARIO_HELP}; an artifact is refused unless made for it (default: the artifact's own)",
    )
    p.add_argument(
        "--charging-time",
        type=options.CHARGING_TIME,
        metavar="Z",
        help="evaluate in the same world with mean charging time Z (e.g. the one measured in flight)",
    )
    add_world_argument(p, " (default: an artifact's own world; flight for --fixed)")
    p.add_argument("--monte-carlo", action="store_true", help="add a Monte Carlo estimate with its interval")
    p.add_argument("--slots", type=options.integer(1, 10**9), default=10_000,
                   help="Monte Carlo: slots per run (default: 10000)")
    p.add_argument("--runs", type=options.integer(2, 10**6), default=100,
                   help="Monte Carlo: independent runs (default: 100)")
    p.add_argument("--seed", type=options.SEED, default=0, help="Monte Carlo: seed (default: 0)")
    p.add_argument(
        "--confidence", type=options.number(0.0, 1.0, low_open=True, high_open=True), default=0.95,
        help="Monte Carlo: interval level (default: 0.95)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    result: dict[str, Any] = {}
    if args.fixed is not None:
        if args.scenario is None:
            raise CommandError("--fixed needs --scenario SCENARIO")
        scenario = load_scenario(args.scenario)
        if not 0 <= args.fixed < scenario.A:
            raise CommandError(
                f"--fixed {args.fixed}: scenario {scenario.name!r} has speed levels 0..{scenario.A - 1}"
            )
        policy = fixed_speed(scenario, args.fixed)
        world: World = args.world or DEFAULT_WORLD
        result["policy"] = f"fixed-speed {args.fixed}"
    else:
        wanted = load_scenario(args.scenario) if args.scenario is not None else None
        artifact = read_artifact(args.artifact, wanted)
        assert artifact.scenario is not None
        scenario, policy = artifact.scenario, artifact.actions
        world = args.world or artifact.world
        result["policy"] = f"{artifact.algorithm} ({artifact.objective}) from {args.artifact}"
        result["made_in_world"] = artifact.world
    if args.charging_time is not None:
        if not args.charging_time >= 1.0:
            raise CommandError(f"--charging-time: expected at least 1 slot, got {args.charging_time}")
        scenario = scenario.with_charging_time(args.charging_time)
    result["scenario"] = scenario.name
    result["world"] = world
    result["charging_mean_slots"] = scenario.z
    result.update(exact_figures(scenario, policy, world).to_dict())
    if args.monte_carlo:
        if args.runs < 2 or args.slots < 1:
            raise CommandError("--monte-carlo needs --runs ≥ 2 and --slots ≥ 1")
        if not 0.0 < args.confidence < 1.0:
            raise CommandError(f"--confidence: expected a level in (0, 1), got {args.confidence}")
        mc = monte_carlo(
            scenario, policy, slots=args.slots, runs=args.runs, seed=args.seed, confidence=args.confidence,
            world=world,
        )
        result["monte_carlo"] = mc.to_dict()
    emit(result, args.json)
    return 0
