"""The command line: a fast world keeps every slot; bad input ends with one clear error."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from companion.ports import free_port

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil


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


def test_udpin_link_answers_whoever_speaks(mock_autopilot_factory) -> None:  # type: ignore[no-untyped-def]
    port = free_port()
    mock_autopilot_factory(connect=f"udpin://127.0.0.1:{port}", scenario="tiny")
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, dialect="common")
    try:
        deadline = time.monotonic() + 10
        heartbeat = None
        while heartbeat is None and time.monotonic() < deadline:
            gcs.mav.heartbeat_send(6, 8, 0, 0, 0)  # the mock learns where to send from this
            heartbeat = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        assert heartbeat is not None and heartbeat.get_srcSystem() == 1
        gcs.mav.command_long_send(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_UNSUPPORTED
    finally:
        gcs.close()
