"""JSON out without NaN: `json.dumps` writes `NaN` and `Infinity` by default, which no JSON parser takes.

A figure that is not a number (a NaN reward rate, an infinite interval) is written as `null`.
"""

from __future__ import annotations

import json
import math
from typing import Any


def finite(value: Any) -> Any:
    """`value` with every non-finite float (at any depth) replaced by None; tuples become lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: finite(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [finite(item) for item in value]
    return value


def dumps_finite(value: Any, **options: Any) -> str:
    """`json.dumps` of `finite(value)`, refusing anything that still is not JSON (`allow_nan=False`)."""
    return json.dumps(finite(value), allow_nan=False, **options)
