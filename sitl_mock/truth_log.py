"""The ground-truth log: one JSON object per line, what really happened (docs/sitl_mock.md)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import IO, Any

SCHEMA = "fast-or-slow/mock-truth/1"


def _clean(value: Any) -> Any:
    # JSON has no NaN or infinity: write them as null.
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


class GroundTruthLog:
    def __init__(self, path: Path | None) -> None:
        self.path = path
        self._file: IO[str] | None = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = path.open("w", encoding="utf-8", buffering=1)

    def write(self, record: dict[str, Any]) -> None:
        if self._file is not None:
            self._file.write(json.dumps(_clean(record), separators=(",", ":")) + "\n")

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
