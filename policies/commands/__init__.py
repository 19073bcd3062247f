"""Subcommands of the `policies` command line, one module each (see `policies.cli`)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, TypeAlias

from policies.world.scenario import Scenario, load

Subparsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"


class CommandError(ValueError):
    """Bad command-line input that no other error names; the message says what would be right."""


SCENARIO_HELP = "a scenario file, or the name of a shipped scenario (paper, tiny)"


def load_scenario(value: str) -> Scenario:
    """Load in the handler, not as an argparse `type=`, so that its error reaches `policies.cli`."""
    return load(value)


def emit(result: dict[str, Any], as_json: bool) -> None:
    """One JSON object on stdout (`--json`), or one `key: value` line per entry."""
    if as_json:
        json.dump(result, sys.stdout, sort_keys=False)
        sys.stdout.write("\n")
        return
    for key, value in result.items():
        if isinstance(value, dict):
            inner = ", ".join(f"{k}={_fmt(v)}" for k, v in value.items())
            print(f"{key}: {inner}")
        else:
            print(f"{key}: {_fmt(value)}")


def _fmt(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)
