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
                          (["--scenario", "tiny", "--speedup", "0"],
                           "argument --speedup: expected a finite number in (0, 1000]")]:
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


def test_the_campaigns_bad_options_end_in_one_error_line(tmp_path: Path) -> None:
    """Issue 12's cases: each is refused before the mock opens a socket, with one line naming it."""
    short_key = tmp_path / "short.key"
    short_key.write_text("abcd\n")
    cases = [
        (["--duration", "nan"], "argument --duration: expected a finite number"),
        (["--duration", "-5"], "argument --duration"),
        (["--over-route-m", "-3"], "argument --over-route-m: expected a finite number in [0, 10000]"),
        (["--over-route-m", "inf"], "argument --over-route-m"),
        (["--speedup", "nan"], "argument --speedup"),
        (["--seed", str(2**70)], "argument --seed: expected an integer"),
        (["--control-port", "70000"], "argument --control-port: expected an integer in 0..65535"),
        (["--connect", "udpout://127.0.0.1:99999"], "the port must be in 1..65535"),
        (["--connect", "udpout://127.0.0.1:0"], "the port must be in 1..65535"),
        (["--mqtt", "mqtt://user:hunter2@127.0.0.1:99999"], "the port is not a number in 1..65535"),
        (["--mqtt", "mqtts://127.0.0.1?ca=/nowhere"], "ca=/nowhere: no such file"),
        (["--log", "/proc/x/truth.jsonl"], "--log /proc/x/truth.jsonl: cannot write"),
        (["--log", str(tmp_path)], "is a directory, expected a file"),
        (["--iot-key-file", str(tmp_path / "none.key")], "cannot read the fleet key"),
        (["--iot-key-file", str(short_key)], "a fleet key needs at least 16 bytes"),
        (["--fault", "nan:link_drop"], "start time nan must be a non-negative number"),
        (["--scenario", "/dev/zero"], "not a regular file"),
    ]
    for extra, message in cases:
        args = ["--scenario", "tiny", *extra]
        result = run(*args)
        assert result.returncode == 2, (extra, result.stderr)
        assert "Traceback" not in result.stderr and "hunter2" not in result.stderr
        errors = [line for line in result.stderr.splitlines() if "error:" in line]
        assert len(errors) == 1 and message in errors[0], (extra, result.stderr)


def test_a_link_port_in_use_is_one_error_line() -> None:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        result = run("--scenario", "tiny", "--connect", f"udpin://127.0.0.1:{port}", "--duration", "5")
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert f"--connect udpin://127.0.0.1:{port}: cannot open the link" in result.stderr
