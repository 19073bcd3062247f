"""`policies train ALGORITHM ...`: one module per learner, each exposing `register(subparsers)`.

What every learner's command shares is here: the flags a run is given (scenario, steps, seed, artifact,
output) and their checks, so that each learner adds only its own.
"""

from __future__ import annotations

import argparse
import importlib
from typing import TypeVar

from policies.commands import (
    SCENARIO_HELP,
    CommandError,
    Subparsers,
    add_world_argument,
    load_scenario,
    options,
    output_dir,
)
from policies.learn.hyperparameters import flag, from_arguments
from policies.world.scenario import Scenario

T = TypeVar("T")

TRAINERS = ("policies.commands.train_qlearning", "policies.commands.train_d3ql")
"""Modules whose `register(subparsers)` adds `policies train <algorithm>`."""


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("train", help="train a learner on the simulator", description=__doc__)
    algorithms = p.add_subparsers(dest="algorithm", required=True, metavar="ALGORITHM")
    for name in TRAINERS:
        importlib.import_module(name).register(algorithms)


def add_run_arguments(p: argparse.ArgumentParser, *, seed_help: str) -> None:
    """`--scenario`, `--steps`, `--seed` (what it seeds: `seed_help`) and `--out`."""
    p.add_argument("--scenario", required=True, help=SCENARIO_HELP)
    p.add_argument("--steps", type=options.STEPS, required=True,
                   help="environment steps (slots summed over the batch)")
    p.add_argument("--seed", type=options.SEED, required=True, help=seed_help)
    p.add_argument("--out", required=True, metavar="ARTIFACT", help="artifact directory to write")
    add_world_argument(p)


def add_output_arguments(p: argparse.ArgumentParser) -> None:
    """`--no-progress` and `--json`."""
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run_inputs(args: argparse.Namespace, config_class: type[T], *, environments: str) -> tuple[Scenario, T]:
    """The scenario and the learner's configuration (`config_class` from its flags), or a CommandError
    naming the flag: steps and the number of parallel environments (the field `environments`) ≥ 1."""
    scenario = load_scenario(args.scenario)
    output_dir(args.out, "--out")
    if args.steps < 1:
        raise CommandError(f"--steps: expected a positive number of steps, got {args.steps}")
    try:
        config = from_arguments(config_class, args)
    except (TypeError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    count = getattr(config, environments)
    if count < 1:
        raise CommandError(f"{flag(environments)}: expected at least 1 environment, got {count}")
    return scenario, config
