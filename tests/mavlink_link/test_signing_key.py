"""The signing key file the companion and the mock both read (`mavlink_link.load_signing_key`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mavlink_link import SigningKeyError, load_signing_key


def test_the_key_file_is_one_line_of_64_hex_digits(tmp_path: Path) -> None:
    key = tmp_path / "k"
    key.write_text("00ff" * 16 + "\n")
    assert load_signing_key(key) == bytes.fromhex("00ff" * 16)
    key.write_text("00ff" * 8)
    with pytest.raises(SigningKeyError, match="got 16"):
        load_signing_key(key)


@pytest.mark.parametrize(("content", "message"), [
    (b"zz" * 32, "expected one line of 64 hex digits"),
    (b"\xff" * 64, "expected one line of 64 hex digits"),
    (b"00" * 40, "expected 32 bytes"),
])
def test_a_bad_key_file_is_named_with_what_is_wrong(tmp_path: Path, content: bytes, message: str) -> None:
    key = tmp_path / "bad.key"
    key.write_bytes(content)
    with pytest.raises(SigningKeyError, match=f"--mavlink-key-file {key}: {message}"):
        load_signing_key(key)


def test_a_missing_key_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(SigningKeyError, match="cannot read"):
        load_signing_key(tmp_path / "absent.key")
