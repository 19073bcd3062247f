"""The `policies` command line: solve, evaluate, train, export (and what others register).

Each subcommand lives in a module of `policies.commands` that exposes
`register(subparsers) -> None`; `register` adds its parser and sets `handler=` to a function
`(args) -> int`. Adding a command is one line in `COMMANDS`. Bad input (a scenario file, an
artifact, a policy table) ends with one line on stderr naming what is wrong and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from policies.artifacts.artifact import ArtifactError
from policies.commands import CommandError
from policies.exact.policy_check import PolicyError
from policies.io import InputFileError, OutputPathError
from policies.world.scenario import ScenarioError

COMMANDS = (
    "policies.commands.solve",
    "policies.commands.evaluate",
    "policies.commands.train",
    "policies.commands.export",
    "policies.commands.pretrain",
    "policies.commands.compare",
    "policies.commands.experiments",
    "policies.commands.calibrate",
)
"""Modules whose `register(subparsers)` adds a subcommand, in the order `--help` lists them."""

USAGE_ERROR = 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="policies",
        description="The paper's world: exact optima, baselines, learners, evaluation, export.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed its message (or --help)
        return exc.code if isinstance(exc.code, int) else USAGE_ERROR
    try:
        code: int = args.handler(args)
    except (ScenarioError, ArtifactError, PolicyError, CommandError, InputFileError, OutputPathError) as exc:
        print(f"policies: error: {exc}", file=sys.stderr)
        return USAGE_ERROR
    return code


if __name__ == "__main__":
    sys.exit(main())
