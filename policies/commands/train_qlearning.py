"""`policies train qlearning --scenario SCENARIO --steps N --seed S --out ARTIFACT`."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from policies.artifact import write_artifact
from policies.commands import SCENARIO_HELP, CommandError, Subparsers, emit, load_scenario
from policies.hyperparameters import add_arguments, from_arguments
from policies.qlearning import QLearningConfig, train


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("qlearning", help="tabular Q-learning (paper section IV)", description=__doc__)
    p.add_argument("--scenario", required=True, help=SCENARIO_HELP)
    p.add_argument("--steps", type=int, required=True, help="environment steps (slots summed over the batch)")
    p.add_argument("--seed", type=int, required=True, help="seed of the simulator and the exploration")
    p.add_argument("--out", required=True, metavar="ARTIFACT", help="artifact directory to write")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_arguments(p, QLearningConfig)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.steps < 1:
        raise CommandError(f"--steps: expected a positive number of steps, got {args.steps}")
    try:
        config = from_arguments(QLearningConfig, args)
    except (TypeError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    if config.envs < 1:
        raise CommandError(f"--envs: expected at least 1 environment, got {config.envs}")
    result = train(scenario, args.steps, args.seed, config, progress=not args.no_progress)
    hyper = dataclasses.asdict(config)
    hyper["gamma"] = scenario.gamma if config.gamma is None else config.gamma
    out = write_artifact(
        args.out,
        scenario,
        result.policy,
        algorithm="qlearning",
        objective="discounted",
        hyperparameters=hyper,
        steps=result.steps,
        seed=args.seed,
    )
    summary: dict[str, Any] = {"scenario": scenario.name, "algorithm": "qlearning", "steps": result.steps}
    summary.update(result.curve[-1].figures.to_dict())
    summary.update(
        {
            "seconds": result.seconds,
            "steps_per_second": result.steps / result.seconds,
            "updates_per_second": result.updates / result.seconds,
            "artifact": str(out),
        }
    )
    emit(summary, args.json)
    return 0
