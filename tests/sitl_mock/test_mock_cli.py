"""The command line: a fast world keeps every slot; bad input ends with one clear error."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


def run(*args: str) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "sitl_mock", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=60)


def test_every_slot_is_logged_at_its_start_even_at_a_high_speedup(tmp_path: Path) -> None:
    log = tmp_path / "truth.jsonl"
    result = run("--scenario", "tiny", "--speedup", "200", "--duration", "400", "--log", str(log),
                 "--connect", "udpout://127.0.0.1:9")
    assert result.returncode == 0, result.stderr
    records = [json.loads(line) for line in log.read_text().splitlines()]
    slots = [r for r in records if r["kind"] == "slot"]
    assert [r["slot"] for r in slots] == list(range(len(slots))) and len(slots) >= 400
    assert all(r["t"] == r["slot"] * 1.0 for r in slots)
    summary = json.loads(result.stdout.splitlines()[-1])["summary"]
    assert summary["slots"] == len(slots) and records[-1]["kind"] == "summary"
    assert records[0]["kind"] == "start" and records[0]["scenario"] == "tiny"


def test_bad_arguments_give_one_clear_error() -> None:
    for args, message in [(["--scenario", "nowhere"], "nowhere: cannot read scenario file"),
                          (["--scenario", "tiny", "--connect", "tcp://1.2.3.4:5"], "expected udpout://HOST:PORT"),
                          (["--scenario", "tiny", "--mqtt", "http://broker"], "expected mqtt://HOST[:PORT]"),
                          (["--scenario", "tiny", "--speedup", "0"], "--speedup 0.0: expected a number")]:
        result = run(*args)
        assert result.returncode == 2
        errors = [line for line in result.stderr.splitlines() if line.startswith("sitl-mock: error:")]
        assert len(errors) == 1 and message in errors[0], result.stderr
