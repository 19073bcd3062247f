"""`companion fly --mavlink-key-file` (the pymavlink link, MAVLink 2 signed) against the mock
signing as PX4 with MAV_SIGN_CFG 2 (`sitl-mock --mavlink-key-file`)."""

from __future__ import annotations

import secrets
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from companion_process import CompanionProcess, wait_until
from mock_autopilot import MockAutopilot

from companion.ports import free_port

pytestmark = pytest.mark.e2e

SPEEDUP = 5.0


def key_file(path: Path) -> Path:
    path.write_text(secrets.token_hex(32) + "\n")
    return path


def test_a_signed_flight_flies_its_route_and_a_battery_cycle_with_signed_traffic_only(
    tmp_path: Path, mock_autopilot_factory: Callable[..., MockAutopilot],
    companion_factory: Callable[..., CompanionProcess], tiny_policy: Path,
) -> None:
    key = key_file(tmp_path / "mavlink.key")
    port = free_port()
    companion = companion_factory(port, tiny_policy, extra=["--mavlink-key-file", str(key), "--charges", "1"])
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny", speedup=SPEEDUP,
                                  seed=3, extra=["--mavlink-key-file", str(key)])
    assert companion.wait(timeout=90) == 0, companion.stderr()[-3000:]
    summary = companion.summary()
    assert summary["outcome"] == "done"
    assert summary["charges"] == 1
    assert len(mock.events("battery_swapped")) == 1
    route = companion.route_slots()
    # Tiny's flight world affords a few route slots per battery (tests/e2e/test_battery_cycles.py).
    assert len(route) >= 2, [(r["slot"], r["kind"]) for r in companion.slots()]
    slots = [r["slot"] for r in companion.slots()]
    assert slots == list(range(slots[0], slots[0] + len(slots)))  # nothing skipped, nothing twice
    # Every route slot the companion recorded, the mock flew at the same place.
    truth = {r["slot"]: r for r in mock.truth("slot")}
    for record in route:
        assert record["global_location"] == truth[record["slot"]]["g"], (record, truth[record["slot"]])
    # The mock (requiring signatures, as PX4 with MAV_SIGN_CFG 2) refused nothing: all of the
    # companion's traffic (heartbeats, commands, setpoints) was signed with the key.
    assert mock.status()["mavlink_unsigned_refused"] == 0
    assert "signature" not in companion.stderr()


def test_a_wrong_key_is_refused_and_the_companion_exits_non_zero_without_arming(
    tmp_path: Path, mock_autopilot_factory: Callable[..., MockAutopilot],
    companion_factory: Callable[..., CompanionProcess], tiny_policy: Path,
) -> None:
    port = free_port()
    companion = companion_factory(port, tiny_policy,
                                  extra=["--mavlink-key-file", str(key_file(tmp_path / "ours.key")),
                                         "--slots", "3"])
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny", speedup=SPEEDUP,
                                  seed=3, extra=["--mavlink-key-file", str(key_file(tmp_path / "px4.key"))])
    # The mock refuses the companion's heartbeats (signed with another key) ...
    wait_until(lambda: mock.status()["mavlink_unsigned_refused"] > 0, timeout=30,
               what="the mock refusing the companion's messages")
    # ... and the companion, refusing the mock's, never hears an autopilot.
    assert companion.wait(timeout=60) == 3, companion.stderr()[-3000:]
    summary = companion.summary()
    assert summary["outcome"].startswith("vehicle_error: no autopilot with system id 1"), summary["outcome"]
    assert "refused for a bad or missing signature" in summary["outcome"]
    assert companion.route_slots() == []
    status = mock.status()
    assert not status["armed"] and status["mode"] != "OFFBOARD"


@pytest.mark.parametrize(("content", "says"), [
    (None, "cannot read"),
    ("not hex\n", "expected one line of 64 hex digits"),
    ("ab" * 16 + "\n", "expected 32 bytes (64 hex digits), got 16"),
])
def test_a_bad_key_file_is_one_line_and_exit_2_before_connecting(
    tmp_path: Path, tiny_policy: Path, content: str | None, says: str,
) -> None:
    key = tmp_path / "mavlink.key"
    if content is not None:
        key.write_text(content)
    port = free_port()
    done = subprocess.run(
        [sys.executable, "-m", "companion", "fly", "--connect", f"udpin://127.0.0.1:{port}",
         "--scenario", "tiny", "--policy", str(tiny_policy), "--mavlink-key-file", str(key),
         "--store", str(tmp_path / "p.sqlite")],
        capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"companion: error: --mavlink-key-file {key}: {says}"), lines
