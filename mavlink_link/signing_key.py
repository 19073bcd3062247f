"""A MAVLink 2 signing key file: one line of 64 hex digits (32 bytes, PX4's key length)."""

from __future__ import annotations

from pathlib import Path

KEY_BYTES = 32
MAX_FILE_BYTES = 4096
"""More than any key file holds: a larger file is refused without being read whole."""


class SigningKeyError(ValueError):
    """A MAVLink signing key file that cannot be used; the message names it and why."""


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte key of `path` (`--mavlink-key-file` of the companion and of the mock)."""
    where = Path(path)
    try:
        with where.open("rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
        secret = bytes.fromhex(data.decode("ascii").strip())
    except OSError as exc:
        raise SigningKeyError(f"--mavlink-key-file {where}: cannot read ({exc.strerror})") from None
    except (UnicodeDecodeError, ValueError):
        raise SigningKeyError(f"--mavlink-key-file {where}: expected one line of 64 hex digits") from None
    if len(secret) != KEY_BYTES:
        raise SigningKeyError(f"--mavlink-key-file {where}: expected {KEY_BYTES} bytes (64 hex digits), "
                              f"got {len(secret)}")
    return secret
