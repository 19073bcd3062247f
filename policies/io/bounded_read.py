"""Reading a file a user named, with a size limit: `/dev/zero`, a FIFO or a 50 GB file ends in an error.

Every file the project reads from outside (scenario TOML, manifest, policy table, `policy.npz`) goes
through here, so that none can hang a command, fill its memory, or end it in a traceback.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

MAX_NESTING = 64
"""Deepest JSON nesting accepted (the project's documents nest 4 deep; json.loads recurses)."""


class InputFileError(ValueError):
    """A file cannot be read as asked; the message names it and says why (`reason` alone)."""

    def __init__(self, path: str | Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = str(path)
        self.reason = reason


def _opened_regular(path: Path) -> int:
    try:
        # O_NONBLOCK: opening a FIFO nobody writes to must not hang; a regular file ignores it.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as exc:
        raise InputFileError(path, exc.strerror or str(exc)) from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = "a directory" if stat.S_ISDIR(mode) else "not a regular file (a device, FIFO or socket)"
        raise InputFileError(path, kind)
    return fd


def read_bounded(path: str | Path, limit_bytes: int) -> bytes:
    """The bytes of the regular file `path`, refused past `limit_bytes` (InputFileError)."""
    where = Path(path)
    fd = _opened_regular(where)
    with os.fdopen(fd, "rb") as f:
        data = f.read(limit_bytes + 1)
    if len(data) > limit_bytes:
        raise InputFileError(where, f"larger than the limit of {limit_bytes:,} bytes")
    return data


def check_regular_file(path: str | Path, limit_bytes: int) -> int:
    """The size of the regular file `path`, refused past `limit_bytes` (InputFileError)."""
    where = Path(path)
    fd = _opened_regular(where)
    try:
        size = os.fstat(fd).st_size
    finally:
        os.close(fd)
    if size > limit_bytes:
        raise InputFileError(where, f"{size:,} bytes, larger than the limit of {limit_bytes:,} bytes")
    return size


def nesting_depth(text: str) -> int:
    """How deep brackets nest in a JSON text (strings skipped): checked before json.loads recurses."""
    depth = deepest = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            if escaped:
                escaped = False
            elif char == "\\":
                escaped = True
            elif char == '"':
                in_string = False
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def parse_json(text: str, where: str, max_nesting: int = MAX_NESTING) -> Any:
    """Strict JSON (no NaN, Infinity, nesting past `max_nesting`); InputFileError otherwise."""
    if nesting_depth(text) > max_nesting:
        raise InputFileError(where, f"JSON nested deeper than {max_nesting} levels")
    try:
        return json.loads(text, parse_constant=_no_constant)
    except (ValueError, RecursionError) as exc:
        raise InputFileError(where, f"not valid JSON ({exc})") from None


def read_json_document(path: str | Path, limit_bytes: int) -> Any:
    """A JSON file, bounded in size and nesting, UTF-8, strict; InputFileError naming what is wrong."""
    where = Path(path)
    data = read_bounded(where, limit_bytes)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(where, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return parse_json(text, str(where))


def read_json_file(path: Path, limit_bytes: int, *, what: str, missing: str,
                   error: Callable[[str], Exception]) -> Any:
    """`read_json_document`, with the caller's error type: `error(missing)` when there is no file,
    `error("PATH: cannot read the WHAT (why)")` when it cannot be read."""
    if not path.exists():
        raise error(missing)
    try:
        return read_json_document(path, limit_bytes)
    except InputFileError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.reason})") from None
