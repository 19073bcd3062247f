"""MAVLink 2 signing on the mock: signed ground stations are answered, unsigned and wrongly keyed ones
are not, and a stranger's datagram cannot turn the telemetry of a listening link towards itself."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from mock_autopilot import MockAutopilot

from companion.ports import free_port

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

pytestmark = pytest.mark.slow  # a real mock process
M = mavutil.mavlink
KEY = bytes(range(32))


def station(port: int, key: bytes | None) -> mavutil.mavfile:
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                                      dialect="common")
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True)
    return conn


def heartbeat_answered(conn: mavutil.mavfile, within_s: float) -> object | None:
    """Speak (a heartbeat) until the mock's heartbeat comes back; None if it never does."""
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        message = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.3)
        if message is not None and message.get_srcSystem() == 1:
            return message
    return None


def arm_result(conn: mavutil.mavfile, within_s: float) -> int | None:
    conn.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3)
        if ack is not None and ack.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return int(ack.result)
    return None


def test_only_signed_stations_are_heard(mock_autopilot_factory: Callable[..., MockAutopilot],
                                        tmp_path: Path) -> None:
    key_file = tmp_path / "mavlink.key"
    key_file.write_text(KEY.hex() + "\n")
    port = free_port()
    mock = mock_autopilot_factory(connect=f"udpin://127.0.0.1:{port}", scenario="tiny",
                                  extra=["--mavlink-key-file", str(key_file)])
    intruder = station(port, None)
    wrong_key = station(port, bytes(32))
    signed = station(port, KEY)
    try:
        # Unsigned and wrongly signed stations never get the mock to answer them.
        assert heartbeat_answered(intruder, 2.0) is None
        assert heartbeat_answered(wrong_key, 2.0) is None
        # The signed station is answered, with signed messages.
        heartbeat = heartbeat_answered(signed, 10.0)
        assert heartbeat is not None and signed.mav.signing.goodsig_count > 0
        assert signed.mav.signing.badsig_count == 0
        # An unsigned ARM is dropped: no ACK; the vehicle stays disarmed; the signed station still
        # gets the telemetry (the intruder did not take the link's reply address).
        assert arm_result(intruder, 1.5) is None
        assert heartbeat_answered(signed, 5.0) is not None
        status = mock.status()
        assert status["armed"] is False
        assert status["mavlink_unsigned_refused"] >= 3
        assert arm_result(signed, 5.0) == M.MAV_RESULT_ACCEPTED
    finally:
        for conn in (intruder, wrong_key, signed):
            conn.close()


def test_a_signing_key_that_is_not_32_bytes_is_refused(tmp_path: Path) -> None:
    import subprocess
    import sys

    key_file = tmp_path / "short.key"
    key_file.write_text("abcd\n")
    result = subprocess.run([sys.executable, "-m", "sitl_mock", "--scenario", "tiny", "--mavlink-key-file",
                             str(key_file)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "expected 32 bytes (64 hex digits), got 2" in result.stderr
