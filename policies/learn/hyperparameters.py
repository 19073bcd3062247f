"""Hyperparameter dataclasses as the one source of defaults, command-line flags and manifests.

A learner declares a frozen dataclass whose fields carry a one-line docstring each (CleanRL style).
`add_arguments` turns it into `--flag` options with those docstrings as help, `from_arguments`
builds the dataclass back from parsed arguments, and `asdict` (from dataclasses) is what gets
written into the artifact's manifest.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import math
import textwrap
import typing
from dataclasses import dataclass
from typing import Any, TypeVar

T = TypeVar("T")


def field_docs(cls: type) -> dict[str, str]:
    """The docstring written under each field of a dataclass, by field name."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body if isinstance(tree.body[0], ast.ClassDef) else []
    docs: dict[str, str] = {}
    for before, after in itertools.pairwise(body):
        if (
            isinstance(before, ast.AnnAssign)
            and isinstance(before.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[before.target.id] = " ".join(after.value.value.split())
    return docs


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def add_arguments(parser: argparse.ArgumentParser, cls: type, skip: tuple[str, ...] = ()) -> None:
    """One `--flag` per field of the dataclass `cls` (bool fields get `--flag/--no-flag`)."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    group = parser.add_argument_group(f"{cls.__name__} (defaults as shown)")
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        kind = _without_none(hints[f.name])
        help_text = f"{docs.get(f.name, '')} (default: {f.default!r})"
        if kind is bool:
            group.add_argument(
                flag(f.name), action=argparse.BooleanOptionalAction, default=None, help=help_text
            )
            continue
        choices = typing.get_args(kind) if typing.get_origin(kind) is typing.Literal else None
        convert = type(choices[0]) if choices else kind
        if convert not in (int, float, str):
            raise TypeError(f"{cls.__name__}.{f.name}: cannot make a flag of type {kind!r}")
        group.add_argument(
            flag(f.name),
            type=convert,
            choices=choices,
            default=None,
            metavar=None if choices else f.name.upper(),
            help=help_text,
        )


def _without_none(kind: Any) -> Any:
    """`float | None` → `float`: an optional field's flag takes the value; leaving it out keeps None."""
    args = [a for a in typing.get_args(kind) if a is not type(None)]
    if type(None) in typing.get_args(kind) and len(args) == 1:
        return args[0]
    return kind


def from_arguments(cls: type[T], args: argparse.Namespace, **overrides: Any) -> T:
    """The dataclass with the defaults replaced by every flag given on the command line."""
    given = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(cls)  # type: ignore[arg-type]
        if getattr(args, f.name, None) is not None
    }
    given.update(overrides)
    return cls(**given)


@dataclass(frozen=True)
class Range:
    """The values a numeric hyperparameter may take: [low, high], either end open."""

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False

    def holds(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return math.isfinite(value) and above and below

    def __str__(self) -> str:
        left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
        return f"{left}{self.low:g}, {self.high:g}{right}"


def check_ranges(config: Any, ranges: dict[str, Range]) -> None:
    """ValueError naming the flag of the first field outside its range (None fields are skipped).

    Called from each hyperparameter dataclass's `__post_init__`, so that a NaN learning rate or a
    discount of 1 is refused before a run, not discovered in the manifest after it.
    """
    for name, allowed in ranges.items():
        value = getattr(config, name)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or not allowed.holds(value):
            raise ValueError(f"{flag(name)} {value!r}: expected a finite number in {allowed}")
