"""Bad input from a peer: refusing ACKs, rejected setpoints, garbage bytes; the mock keeps flying."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
from mock_autopilot import MockAutopilot
from mock_clients import GroundStation
from pymavlink import mavutil
from test_ground_station import OFFBOARD, start_mock, take_off

pytestmark = pytest.mark.slow  # real processes and a flight: seconds each
M = mavutil.mavlink


def test_malformed_and_unsupported_commands_get_px4s_acks(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation) -> None:
    """The results PX4's Commander::handle_command gives (commander/Commander.cpp)."""
    gcs = ground_station
    mock = start_mock(mock_autopilot_factory, gcs)
    assert gcs.command(31999) == M.MAV_RESULT_UNSUPPORTED  # a command the mock does not know
    assert gcs.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, 0, 47.0, 8.0, 500) == M.MAV_RESULT_UNSUPPORTED
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, math.nan) == M.MAV_RESULT_DENIED
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 7) == M.MAV_RESULT_UNSUPPORTED  # as PX4
    # A DO_SET_MODE naming no PX4 mode (main 9, or no CUSTOM_MODE flag) is ACCEPTED and changes nothing.
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 9, 0) == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 0, 4, 3) == M.MAV_RESULT_ACCEPTED
    assert gcs.mode()[:2] == (4, 3)  # still HOLD
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED  # AUTO READY
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, math.nan, 0) == M.MAV_RESULT_DENIED
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, 9999) == M.MAV_RESULT_DENIED
    assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000) == M.MAV_RESULT_DENIED
    # Takeoff while disarmed is a mode change (always allowed disarmed); an altitude far below home
    # is raised to MIS_TAKEOFF_ALT (navigator/takeoff.cpp).
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, -5000.0) == M.MAV_RESULT_ACCEPTED
    gcs.wait_mode(4, 2)
    raised = mock.events("takeoff_raised")
    assert raised and raised[0]["height_m"] == 2.5
    # COMMAND_INT is answered the same way.
    gcs.conn.mav.command_int_send(1, 1, 0, 31998, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    assert gcs.wait("COMMAND_ACK", condition=lambda m: m.command == 31998).result == M.MAV_RESULT_UNSUPPORTED
    # Garbage datagrams and a message with a broken checksum are dropped.
    address = gcs.mock_address()
    gcs.conn.port.sendto(b"\xfd\x09garbage-that-is-not-mavlink" * 10, address)
    packed = bytearray(gcs.conn.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(gcs.conn.mav))
    packed[-1] ^= 0xFF
    gcs.conn.port.sendto(bytes(packed), address)
    gcs.conn.port.sendto(b"", address)
    # ... and the vehicle still answers and still arms: armed in TAKEOFF, it climbs.
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert gcs.mode()[2]
    gcs.wait("LOCAL_POSITION_NED", condition=lambda m: m.z < -1.0)
    status = mock.status()
    assert status["bad_mavlink"] >= 1 and status["commands_refused"] >= 9 and mock.running
    refused = mock.events("command_refused")
    assert any("param1 must be 0 or 1" in e["text"] for e in refused)


def test_nan_and_absurd_setpoints_are_rejected(mock_autopilot_factory: Callable[..., MockAutopilot],
                                               ground_station: GroundStation) -> None:
    gcs = ground_station
    mock = start_mock(mock_autopilot_factory, gcs)
    take_off(gcs)

    def bad() -> None:
        gcs.velocity_setpoint(math.nan, 0.0, 0.0)
        gcs.velocity_setpoint(1e6, 0.0, 0.0)
        gcs.velocity_setpoint(1.0, 0.0, 0.0, frame=M.MAV_FRAME_GLOBAL_INT)
        gcs.velocity_setpoint(1.0, 0.0, 0.0, mask=3527 | 8)  # vx ignored but vy, vz used

    received = gcs.pump(0.5, send=bad)
    texts = [m.text for m in received if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("Setpoint rejected") for t in texts), texts
    # None of them counts as a setpoint stream: OFFBOARD is refused.
    assert gcs.set_mode(OFFBOARD) == M.MAV_RESULT_TEMPORARILY_REJECTED
    # In OFFBOARD with a good stream, a NaN setpoint does not replace the last good one.
    gcs.pump(0.3, send=lambda: gcs.velocity_setpoint(0.0, 3.0, 0.0))
    gcs.conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, OFFBOARD, 0, 0, 0, 0, 0)

    def good_then_nan() -> None:
        gcs.velocity_setpoint(0.0, 3.0, 0.0)
        gcs.velocity_setpoint(0.0, math.inf, 0.0)

    received = gcs.pump(1.5, send=good_then_nan)
    last = [m for m in received if m.get_type() == "LOCAL_POSITION_NED"][-1]
    assert abs(last.vy - 3.0) < 0.2 and math.isfinite(last.x)
    heartbeats = [m for m in received if m.get_type() == "HEARTBEAT"]
    assert (heartbeats[-1].custom_mode >> 16) & 0xFF == OFFBOARD
    summary = mock.stop()
    assert summary is not None and summary["setpoints_rejected"] > 20
    assert mock.returncode == 0
