"""`ground`'s command line: a bad option is one line naming it, exit 2, before anything connects."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest


def ground(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ground", *args], capture_output=True, text=True, timeout=60,
                          cwd=cwd)


@pytest.mark.parametrize(("args", "named"), [
    (["serve"], "--mqtt"),
    (["serve", "--mqtt", "ftp://host"], "'ftp'"),
    (["serve", "--mqtt", "mqtt://127.0.0.1:1883", "--db", "mysql://db"], "'mysql'"),
    (["serve", "--mqtt", "mqtt://127.0.0.1:1883", "--db", "sqlite://ground.db"], "three slashes"),
    (["serve", "--mqtt", "mqtt://127.0.0.1:1883", "--http", "8080"], "--http"),
    (["serve", "--mqtt", "mqtt://127.0.0.1:1883", "--http", "127.0.0.1:99999"], "--http"),
    (["serve", "--mqtt", "mqtt://127.0.0.1:1883", "--scenario", "no-such-world"], "no-such-world"),
    (["serve", "--mqtt", "mqtt://127.0.0.1:1883", "--share", "a/#"], "--share"),
    (["export", "--format", "xml", "--out", "x"], "--format"),
    (["export", "--format", "csv", "--out", "x.csv", "--db", "sqlite:///missing.sqlite"], "missing.sqlite"),
    (["export", "--format", "csv", "--out", "no/such/dir/x.csv"], "no/such/dir"),
    (["fly"], "invalid choice"),
])
def test_a_bad_option_is_one_line_naming_it_and_exit_2(args: list[str], named: str, tmp_path: Path) -> None:
    result = ground(*args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ground: error:") and named in lines[0], result.stderr
    assert list(tmp_path.iterdir()) == []  # nothing created: checked before any database is opened


def test_a_dashboard_address_in_use_is_refused_before_the_database_is_touched(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = ground("serve", "--mqtt", "mqtt://127.0.0.1:1", "--db", f"sqlite:///{tmp_path / 'g.sqlite'}",
                        "--http", f"127.0.0.1:{port}", cwd=tmp_path)
    assert result.returncode == 2 and "cannot listen" in result.stderr
    assert not (tmp_path / "g.sqlite").exists()


def test_an_unreachable_postgresql_is_one_line_and_exit_1(tmp_path: Path) -> None:
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    result = ground("serve", "--mqtt", "mqtt://127.0.0.1:1", "--db", f"postgresql://nobody@127.0.0.1:{port}/x",
                    "--http", "127.0.0.1:0", cwd=tmp_path)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot connect" in lines[0], result.stderr
