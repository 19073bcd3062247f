"""Checking an output path before the work that fills it: a training run must not end in a traceback
an hour later because `--out` names a read-only place.

Permissions alone say little (root may write anywhere that is not read-only), so the check tries:
it makes the directory (as the writer would) and creates and removes a temporary file in it.
"""

from __future__ import annotations

import tempfile
from pathlib import Path


class OutputPathError(ValueError):
    """An output path cannot be written; the message names it and says why."""


def _probe(directory: Path, shown: Path) -> None:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=directory):
            pass
    except FileExistsError:
        raise OutputPathError(f"{shown}: {directory} exists and is not a directory") from None
    except OSError as exc:
        raise OutputPathError(f"{shown}: cannot write in {directory} ({exc.strerror or exc})") from None


def check_writable_dir(path: str | Path) -> Path:
    """`path` as a directory that can be written (made if missing), or OutputPathError."""
    where = Path(path)
    if where.exists() and not where.is_dir():
        raise OutputPathError(f"{where}: exists and is not a directory")
    _probe(where, where)
    return where


def check_writable_file(path: str | Path) -> Path:
    """`path` as a file that can be created or replaced (its directory made if missing), else an error."""
    where = Path(path)
    if where.is_dir():
        raise OutputPathError(f"{where}: is a directory, expected a file")
    if where.exists() and not where.is_file():
        raise OutputPathError(f"{where}: exists and is not a regular file")
    _probe(where.parent if str(where.parent) else Path(), where)
    if where.exists():
        try:
            with where.open("ab"):
                pass
        except OSError as exc:
            raise OutputPathError(f"{where}: cannot write ({exc.strerror or exc})") from None
    return where
