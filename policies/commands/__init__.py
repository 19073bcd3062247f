"""Subcommands of the `policies` command line, one module each (see `policies.cli`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, TypeAlias

from policies.io.finite_json import dumps_finite
from policies.io.writable import OutputPathError, check_writable_dir, check_writable_file
from policies.world.model import DEFAULT_WORLD, WORLDS
from policies.world.scenario import Scenario, load

Subparsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"


class CommandError(ValueError):
    """Bad command-line input that no other error names; the message says what would be right."""


__all__ = ["SCENARIO_HELP", "CommandError", "Subparsers", "emit", "load_scenario"]

SCENARIO_HELP = "a scenario file, or the name of a shipped scenario (paper, tiny)"


def add_world_argument(p: argparse.ArgumentParser, help_suffix: str = "") -> None:
    """`--world {flight,paper}`: the world as flown (default), or the paper's abstract one."""
    p.add_argument("--world", choices=WORLDS, default=None if help_suffix else DEFAULT_WORLD,
                   help="flight: the world as flown, time away and vehicle limits included (default); "
                        "paper: the paper's abstract world, z standing for the whole time away" + help_suffix)


def load_scenario(value: str) -> Scenario:
    """Load in the handler, not as an argparse `type=`, so that its error reaches `policies.cli`."""
    return load(value)


def output_dir(value: str | Path, flag: str) -> Path:
    """The directory `flag` names, made and tried for writing now, before the work that fills it."""
    try:
        return check_writable_dir(value)
    except OutputPathError as exc:
        raise CommandError(f"{flag} {exc}") from None


def output_file(value: str | Path, flag: str) -> Path:
    """The file `flag` names, its directory tried for writing now, before the work that fills it."""
    try:
        return check_writable_file(value)
    except OutputPathError as exc:
        raise CommandError(f"{flag} {exc}") from None


def emit(result: dict[str, Any], as_json: bool) -> None:
    """One JSON object on stdout (`--json`; a NaN figure is null), or one `key: value` line per entry."""
    if as_json:
        sys.stdout.write(dumps_finite(result) + "\n")
        return
    for key, value in result.items():
        if isinstance(value, dict):
            inner = ", ".join(f"{k}={_fmt(v)}" for k, v in value.items())
            print(f"{key}: {inner}")
        else:
            print(f"{key}: {_fmt(value)}")


def _fmt(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)
