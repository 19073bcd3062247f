"""`policies train qlearning --scenario SCENARIO --steps N --seed S --out ARTIFACT`."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from policies.artifacts.artifact import write_artifact
from policies.commands import Subparsers, emit
from policies.commands.train import add_output_arguments, add_run_arguments, run_inputs
from policies.learn.hyperparameters import add_arguments
from policies.learn.qlearning import QLearningConfig, train


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("qlearning", help="tabular Q-learning (paper section IV)", description=__doc__)
    add_run_arguments(p, seed_help="seed of the simulator and the exploration")
    add_output_arguments(p)
    add_arguments(p, QLearningConfig)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    scenario, config = run_inputs(args, QLearningConfig, environments="envs")
    result = train(scenario, args.steps, args.seed, config, progress=not args.no_progress, world=args.world)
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
        world=args.world,
    )
    summary: dict[str, Any] = {"scenario": scenario.name, "world": args.world, "algorithm": "qlearning",
                               "steps": result.steps}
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
