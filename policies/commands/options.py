"""Argument types that refuse what no command can use: NaN, infinities, integers past int64, negatives.

argparse turns the `ArgumentTypeError` into its one-line `error: argument --flag: ...` and exit 2,
before anything runs.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

INT64_MAX = 2**63 - 1


def integer(low: int = 0, high: int = INT64_MAX) -> Callable[[str], int]:
    """An integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected an integer in {low}..{high}, got {text}")
        return value

    parse.__name__ = "integer"
    return parse


def number(low: float = -math.inf, high: float = math.inf, *, low_open: bool = False,
           high_open: bool = False) -> Callable[[str], float]:
    """A finite number in the interval [low, high] (ends open as asked)."""
    left, right = "(" if low_open else "[", ")" if high_open else "]"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        above = value > low if low_open else value >= low
        below = value < high if high_open else value <= high
        inside = above and below
        if not math.isfinite(value) or not inside:
            raise argparse.ArgumentTypeError(f"expected a finite number in {left}{low:g}, {high:g}{right}, "
                                             f"got {text}")
        return value

    parse.__name__ = "number"
    return parse


SEED = integer(0, 2**32 - 1)
"""A seed every generator takes (numpy, torch and random all accept 32 bits)."""
STEPS = integer(1, 10**10)
COUNT = integer(1, 10**6)
CHARGING_TIME = number(1.0, 1.0e6)
