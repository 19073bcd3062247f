"""pymavlink as a ground station: telemetry, modes, parameters and the offboard rules."""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable

import pytest
from mock_autopilot import MockAutopilot
from mock_clients import GroundStation
from pymavlink import mavutil

from policies.world.scenario import load

pytestmark = pytest.mark.slow  # real processes and a flight: seconds each
M = mavutil.mavlink
SPEEDUP = 4.0
TINY = load("tiny")
AUTO, POSCTL, OFFBOARD = 4, 3, 6
HOLD, RTL, LAND, TAKEOFF = 3, 5, 6, 2


SCENARIO_FRAME = ["--local-origin", "scenario"]
"""These tests place setpoints and checks in the scenario's metres; PX4's own frame (the default) is
tested in test_px4_behaviour.py."""


def start_mock(factory: Callable[..., MockAutopilot], gcs: GroundStation, **kwargs: object) -> MockAutopilot:
    port = gcs.conn.port.getsockname()[1]
    extra = list(kwargs.pop("extra", []))  # type: ignore[call-overload]
    if "--local-origin" not in extra:
        extra += SCENARIO_FRAME
    options: dict[str, object] = {"speedup": SPEEDUP, **kwargs, "extra": extra}
    mock = factory(connect=f"udpout://127.0.0.1:{port}", **options)
    gcs.wait("HEARTBEAT")  # pymavlink's udpin learns where to answer from the first datagram
    return mock


def take_off(gcs: GroundStation) -> None:
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7) == M.MAV_RESULT_ACCEPTED
    gcs.wait_mode(AUTO, HOLD, timeout=30)  # TAKEOFF ends in HOLD at MIS_TAKEOFF_ALT


def test_telemetry_looks_like_px4(mock_autopilot_factory: Callable[..., MockAutopilot],
                                  ground_station: GroundStation) -> None:
    gcs = ground_station
    start_mock(mock_autopilot_factory, gcs, extra=["--local-origin", "boot"])  # PX4's frame
    hb = gcs.wait("HEARTBEAT")
    assert (hb.autopilot, hb.type) == (M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & 128
    assert gcs.mode()[:2] == (AUTO, HOLD)
    status = gcs.wait("SYS_STATUS")
    assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    # Boots on the ground at the station, which is home and, as EKF2 sets it, the local origin.
    a = gcs.wait("LOCAL_POSITION_NED")
    assert (a.x, a.y, a.z) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    home = gcs.wait("HOME_POSITION", timeout=10)
    assert (home.x, home.y) == pytest.approx((0.0, 0.0))
    glob = gcs.wait("GLOBAL_POSITION_INT")
    assert (glob.lat, glob.lon) == (home.latitude, home.longitude)
    # World time runs SPEEDUP times the wall clock in time_boot_ms.
    gcs.pump(0.3)  # read what is queued, so that the next message is fresh
    a = gcs.wait("LOCAL_POSITION_NED")
    t_wall = time.monotonic()
    b = gcs.wait("LOCAL_POSITION_NED", condition=lambda m: m.time_boot_ms > a.time_boot_ms + 6000)
    rate = (b.time_boot_ms - a.time_boot_ms) / 1000 / (time.monotonic() - t_wall)
    assert rate == pytest.approx(SPEEDUP, rel=0.25)
    battery = gcs.wait("BATTERY_STATUS")
    assert battery.battery_remaining == 100 and battery.current_consumed == 0
    # Heartbeats still come at >= 1 Hz of wall time, telemetry at world rates capped at 50 Hz wall.
    received = gcs.pump(2.0)
    beats = sum(m.get_type() == "HEARTBEAT" for m in received)
    positions = sum(m.get_type() == "LOCAL_POSITION_NED" for m in received)
    assert beats >= 2 * min(SPEEDUP, 50) * 0.8
    assert 2 * 50 * 0.7 <= positions <= 2 * 50 * 1.1
    # On request: AUTOPILOT_VERSION (MAVLink 2 capable); rates by SET_MESSAGE_INTERVAL (world µs).
    gcs.drain()
    gcs.conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                   0, 0, 0, 0, 0, 0)
    version = gcs.wait("AUTOPILOT_VERSION")
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_BATTERY_STATUS, 100_000) == 0
    gcs.pump(0.2)
    batteries = sum(m.get_type() == "BATTERY_STATUS" for m in gcs.pump(2.0))
    assert batteries == pytest.approx(2.0 * 10 * SPEEDUP, rel=0.2)  # 10 Hz of world time
    assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_BATTERY_STATUS, -1) == 0
    gcs.pump(0.2)
    assert not any(m.get_type() == "BATTERY_STATUS" for m in gcs.pump(1.0))


def test_modes_parameters_and_landing(mock_autopilot_factory: Callable[..., MockAutopilot],
                                      ground_station: GroundStation) -> None:
    gcs = ground_station
    mock = start_mock(mock_autopilot_factory, gcs)
    gcs.conn.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
    p = gcs.wait("PARAM_VALUE", condition=lambda m: m.param_id == "COM_OF_LOSS_T")
    assert p.param_value == pytest.approx(1.0) and p.param_type == M.MAV_PARAM_TYPE_REAL32
    # INT32 parameters travel bytewise, as PX4 sends them.
    gcs.conn.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", struct.unpack("<f", struct.pack("<i", 5))[0],
                                M.MAV_PARAM_TYPE_INT32)
    p = gcs.wait("PARAM_VALUE", condition=lambda m: m.param_id == "COM_OBL_RC_ACT")
    assert struct.unpack("<i", struct.pack("<f", p.param_value))[0] == 5
    gcs.conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 6.0, M.MAV_PARAM_TYPE_REAL32)
    gcs.wait("PARAM_VALUE", condition=lambda m: m.param_id == "MIS_TAKEOFF_ALT" and m.param_value == 6.0)

    take_off(gcs)
    assert gcs.wait("LOCAL_POSITION_NED").z == pytest.approx(-6.0, abs=0.35)
    assert gcs.wait("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_IN_AIR
    # Not landed: Commander::disarm refuses, which PX4 answers TEMPORARILY_REJECTED.
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert gcs.set_mode(POSCTL) == M.MAV_RESULT_ACCEPTED
    gcs.wait_mode(POSCTL)
    assert gcs.set_mode(AUTO, HOLD) == M.MAV_RESULT_ACCEPTED
    gcs.wait_mode(AUTO, HOLD)
    assert gcs.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    gcs.wait("EXTENDED_SYS_STATE", condition=lambda m: m.landed_state == M.MAV_LANDED_STATE_LANDING)
    gcs.wait("HEARTBEAT", timeout=30, condition=lambda hb: not hb.base_mode & 128)  # auto-disarm
    assert gcs.wait("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
    kinds = [e["event"] for e in mock.events()]
    assert kinds.index("landed") < kinds.index("disarmed")


def test_offboard_needs_setpoints_and_fails_safe_when_they_stop(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation) -> None:
    gcs = ground_station
    mock = start_mock(mock_autopilot_factory, gcs)
    take_off(gcs)
    assert gcs.set_mode(OFFBOARD) == M.MAV_RESULT_TEMPORARILY_REJECTED  # no setpoint stream yet

    def east_5() -> None:
        gcs.velocity_setpoint(0.0, 5.0, 0.0)

    gcs.pump(0.3, send=east_5)
    gcs.conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, OFFBOARD, 0, 0, 0, 0, 0)
    received = gcs.pump(1.5, send=east_5)
    acks = [m for m in received if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_DO_SET_MODE]
    assert acks and acks[0].result == M.MAV_RESULT_ACCEPTED
    moving = [m for m in received if m.get_type() == "LOCAL_POSITION_NED"][-1]
    assert moving.vy == pytest.approx(5.0, abs=0.3)
    # Setpoints stop: after COM_OF_LOSS_T (1 s world) the failsafe takes over (COM_OBL_RC_ACT 0: Position).
    received = gcs.pump(1.0 / SPEEDUP + 1.0)
    modes = [(m.custom_mode >> 16) & 0xFF for m in received if m.get_type() == "HEARTBEAT"]
    assert modes[-1] == POSCTL
    texts = [m.text for m in received if m.get_type() == "STATUSTEXT"]
    assert any("offboard control lost" in t for t in texts), texts
    lost = mock.events("offboard_lost")
    assert len(lost) == 1 and 1.0 <= lost[0]["age_s"] <= 1.0 + 0.2 * SPEEDUP
    # The ground truth counts the setpoints: they rose while streamed and stopped with the stream.
    counts = [r["setpoints_received"] for r in mock.truth("slot")]
    assert counts == sorted(counts) and counts[-1] == mock.status()["setpoints_received"] > 20
    after = [r["setpoints_received"] for r in mock.truth("slot") if r["t"] > lost[0]["t"]]
    assert after and len(set(after)) == 1
    # The vehicle brakes and holds position in POSCTL.
    gcs.pump(2.0)
    assert gcs.wait("LOCAL_POSITION_NED").vy == pytest.approx(0.0, abs=0.1)


def test_offboard_loss_action_return(mock_autopilot_factory: Callable[..., MockAutopilot],
                                     ground_station: GroundStation) -> None:
    gcs = ground_station
    mock = start_mock(mock_autopilot_factory, gcs)
    gcs.conn.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", struct.unpack("<f", struct.pack("<i", 3))[0],
                                M.MAV_PARAM_TYPE_INT32)
    gcs.wait("PARAM_VALUE", condition=lambda m: m.param_id == "COM_OBL_RC_ACT")
    take_off(gcs)
    fly_offboard(gcs)
    # The stream stops: the failsafe returns (waited for as a state, whatever the machine's load).
    gcs.wait_mode(AUTO, RTL, timeout=10)
    gcs.wait("HEARTBEAT", timeout=120, condition=lambda hb: not hb.base_mode & 128)
    end = gcs.wait("LOCAL_POSITION_NED")
    assert (end.x, end.y, end.z) == pytest.approx((*TINY.flight.station_ned, 0.0), abs=0.5)
    lost = mock.events("offboard_lost")
    assert len(lost) == 1 and lost[0]["action"] == "return"


def fly_offboard(gcs: GroundStation, north_mps: float = 2.0) -> None:
    """Stream velocity setpoints, switch to OFFBOARD, and keep streaming until the vehicle is in it."""
    gcs.pump(0.3, send=lambda: gcs.velocity_setpoint(north_mps, 0.0, 0.0))
    gcs.conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, OFFBOARD, 0, 0, 0, 0, 0)
    gcs.pump_until(lambda m: m.get_type() == "HEARTBEAT" and (m.custom_mode >> 16) & 0xFF == OFFBOARD,
                   send=lambda: gcs.velocity_setpoint(north_mps, 0.0, 0.0), timeout=10.0,
                   what="the vehicle showing OFFBOARD")
