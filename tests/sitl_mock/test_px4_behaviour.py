"""The PX4 behaviours a companion depends on, each as PX4's source defines it (docs/sitl_mock.md).

A pymavlink ground station flies the mock; every test waits for states, never for times.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable

import pytest
from mock_autopilot import MockAutopilot
from mock_clients import GroundStation
from pymavlink import mavutil
from test_ground_station import (
    AUTO,
    HOLD,
    LAND,
    OFFBOARD,
    POSCTL,
    RTL,
    TAKEOFF,
    fly_offboard,
    start_mock,
    take_off,
)

from policies.world.scenario import load
from sitl_mock.geodesy import Origin

pytestmark = pytest.mark.slow  # real processes and flights: seconds each
M = mavutil.mavlink
PAPER = load("paper")  # a battery that lasts minutes, not seconds
AWAY_FROM_HOME_M = 25.0


def start_paper(factory: Callable[..., MockAutopilot], gcs: GroundStation, **kwargs: object) -> MockAutopilot:
    return start_mock(factory, gcs, scenario="paper", **kwargs)


def set_int(gcs: GroundStation, name: str, value: int) -> None:
    gcs.conn.mav.param_set_send(1, 1, name.encode(), struct.unpack("<f", struct.pack("<i", value))[0],
                                M.MAV_PARAM_TYPE_INT32)
    gcs.wait("PARAM_VALUE", condition=lambda m: m.param_id == name
             and struct.unpack("<i", struct.pack("<f", m.param_value))[0] == value)


def set_float(gcs: GroundStation, name: str, value: float) -> float:
    gcs.conn.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    return float(gcs.wait("PARAM_VALUE", condition=lambda m: m.param_id == name).param_value)


def disarmed(gcs: GroundStation, timeout: float = 60.0) -> tuple[int, int]:
    """Wait for the heartbeat to show disarmed; the (main, sub) mode it shows then."""
    hb = gcs.wait("HEARTBEAT", timeout, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    return (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF


# --------------------------------------------------------------------------- mode after disarming
def test_landing_from_offboard_ends_in_offboard_as_px4(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation) -> None:
    """UserModeIntention::onDisarm: back to the last user-chosen mode that allows arming."""
    gcs = ground_station
    mock = start_paper(mock_autopilot_factory, gcs, speedup=8.0, extra=["--mode-after-disarm", "px4"])
    take_off(gcs)
    fly_offboard(gcs, 1.0)
    assert gcs.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    gcs.wait_mode(AUTO, LAND)
    assert disarmed(gcs) == (OFFBOARD, 0)
    gcs.wait_mode(OFFBOARD, 0)
    # OFFBOARD without a stream cannot arm; from HOLD it can (a companion's next takeoff).
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert gcs.set_mode(AUTO, HOLD) == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    changes = [(e["from"], e["to"], e["source"]) for e in mock.events("mode")]
    assert ("LAND", "OFFBOARD", "disarmed") in changes


def test_mode_after_disarm_stay_keeps_land(mock_autopilot_factory: Callable[..., MockAutopilot],
                                           ground_station: GroundStation) -> None:
    gcs = ground_station
    start_paper(mock_autopilot_factory, gcs, speedup=8.0, extra=["--mode-after-disarm", "stay"])
    take_off(gcs)
    assert gcs.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    assert disarmed(gcs) == (AUTO, LAND)


def test_mode_changes_while_disarmed_are_always_accepted(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation) -> None:
    """UserModeIntention::change: "Always allow mode change while disarmed"; arming checks the mode."""
    gcs = ground_station
    start_paper(mock_autopilot_factory, gcs, extra=["--mode-after-disarm", "px4"])
    assert gcs.set_mode(OFFBOARD) == M.MAV_RESULT_ACCEPTED  # no setpoint stream, but disarmed
    gcs.wait_mode(OFFBOARD)
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert gcs.set_mode(AUTO, RTL) == M.MAV_RESULT_ACCEPTED
    gcs.wait_mode(AUTO, RTL)
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED  # RTL
    assert gcs.set_mode(POSCTL) == M.MAV_RESULT_ACCEPTED
    # A takeoff chosen on the ground starts when the vehicle is armed.
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7) == M.MAV_RESULT_ACCEPTED
    gcs.wait_mode(AUTO, TAKEOFF)
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    gcs.wait_mode(AUTO, HOLD, timeout=30)
    assert gcs.wait("LOCAL_POSITION_NED").z == pytest.approx(-2.5, abs=0.35)  # MIS_TAKEOFF_ALT


# --------------------------------------------------------------------------- the local frame
@pytest.mark.parametrize("start", ["station", "route"])
def test_local_origin_is_the_boot_position(mock_autopilot_factory: Callable[..., MockAutopilot],
                                           ground_station: GroundStation, start: str) -> None:
    """EKF2 sets the local origin at the first fix: a PX4 booted anywhere reads (0, 0) there."""
    gcs = ground_station
    mock = start_paper(mock_autopilot_factory, gcs, extra=["--local-origin", "boot", "--start", start])
    boot = PAPER.flight.station_ned if start == "station" else PAPER.flight.route_ned[0]
    here = gcs.wait("LOCAL_POSITION_NED")
    assert (here.x, here.y, here.z) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    home = gcs.wait("HOME_POSITION", timeout=10)
    origin = gcs.wait("GPS_GLOBAL_ORIGIN", timeout=15)
    assert (home.x, home.y, home.z) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert (origin.latitude, origin.longitude) == (home.latitude, home.longitude)
    # The station is at PX4 SITL's default home; a vehicle booted elsewhere is elsewhere on earth.
    station = Origin()
    anchor = (round(station.lat_deg * 1e7), round(station.lon_deg * 1e7))
    at_station = (home.latitude, home.longitude) == anchor
    assert at_station == (start == "station"), (home.latitude, home.longitude)
    north_m = (home.latitude / 1e7 - station.lat_deg) * math.pi / 180 * 6_378_137.0
    assert north_m == pytest.approx(boot[0] - PAPER.flight.station_ned[0], abs=0.05)
    # A position setpoint in the reported frame lands where the reported frame says.
    take_off(gcs)
    gcs.pump(0.3, send=lambda: gcs.position_setpoint(3.0, -2.0, -2.5))
    gcs.conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, OFFBOARD, 0, 0, 0, 0, 0)

    def there() -> bool:
        received = gcs.pump(0.2, send=lambda: gcs.position_setpoint(3.0, -2.0, -2.5))
        positions = [m for m in received if m.get_type() == "LOCAL_POSITION_NED"]
        return bool(positions) and math.hypot(positions[-1].x - 3.0, positions[-1].y + 2.0) < 0.2

    for _ in range(200):
        if there():
            break
    status = mock.status()
    assert (status["north"], status["east"]) == pytest.approx((boot[0] + 3.0, boot[1] - 2.0), abs=0.3)


# --------------------------------------------------------------------------- offboard loss
@pytest.mark.parametrize(("rc", "obl", "rcl", "expected"), [
    ("present", 0, 2, (POSCTL, 0)),   # Position with a pilot on the sticks
    ("absent", 0, 2, (AUTO, RTL)),    # ... without RC: NAV_RCL_ACT Return
    ("absent", 1, 3, (AUTO, LAND)),   # Altitude without RC: NAV_RCL_ACT Land
    ("absent", 0, 1, (AUTO, HOLD)),   # NAV_RCL_ACT Hold
    ("absent", 5, 2, (AUTO, HOLD)),   # COM_OBL_RC_ACT Hold needs no RC
])
def test_offboard_loss_as_px4_applies_it(mock_autopilot_factory: Callable[..., MockAutopilot],
                                         ground_station: GroundStation, rc: str, obl: int, rcl: int,
                                         expected: tuple[int, int]) -> None:
    """failsafe.cpp checkModeFallback: COM_OBL_RC_ACT, whose manual fallbacks need RC (NAV_RCL_ACT)."""
    gcs = ground_station
    mock = start_paper(mock_autopilot_factory, gcs, extra=["--rc", rc])
    set_int(gcs, "COM_OBL_RC_ACT", obl)
    set_int(gcs, "NAV_RCL_ACT", rcl)
    take_off(gcs)
    fly_offboard(gcs)
    gcs.wait_mode(*expected, timeout=10)
    assert len(mock.events("offboard_lost")) == 1


@pytest.mark.parametrize("between", ["nothing", "mode_command", "pilot_takeover"])
def test_the_offboard_loss_failsafe_clears_when_the_setpoints_come_back(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation,
        between: str) -> None:
    """failsafe.cpp checkStateAndMode adds the offboard loss as the mode fallback with the default
    ClearCondition::WhenConditionClears (framework.h), and the user's intended mode stays OFFBOARD: fresh
    setpoints put the vehicle back in OFFBOARD by themselves, unless someone chose a mode meanwhile."""
    gcs = ground_station
    mock = start_paper(mock_autopilot_factory, gcs)  # RC present, COM_OBL_RC_ACT 0: POSCTL
    take_off(gcs)
    fly_offboard(gcs)  # streams until OFFBOARD shows, then stops: the failsafe follows
    gcs.wait_mode(POSCTL, timeout=10)
    lost = mock.events("offboard_lost")
    assert len(lost) == 1 and lost[0]["action"] == "position"
    if between == "mode_command":  # a ground station chooses the mode the failsafe already flies
        assert gcs.set_mode(POSCTL) == M.MAV_RESULT_ACCEPTED
    elif between == "pilot_takeover":
        assert mock.control({"fault": "pilot_takeover"})["ok"]
    # The setpoints come back, for a good while (COM_OF_LOSS_T is 1 s here).
    received = mock.status()["setpoints_received"]
    messages = gcs.pump(2.0, send=lambda: gcs.velocity_setpoint(0.0, 2.0, 0.0))
    assert mock.status()["setpoints_received"] >= received + 20  # they did reach the mock
    modes = [(e["to"], e["source"]) for e in mock.events("mode") if e["t"] >= lost[0]["t"]]
    shown = {(m.custom_mode >> 16) & 0xFF for m in messages if m.get_type() == "HEARTBEAT"}
    if between == "nothing":
        assert modes == [("POSCTL", "failsafe"), ("OFFBOARD", "failsafe cleared")], modes
        assert OFFBOARD in shown
        assert mock.status()["mode"] == "OFFBOARD"
    else:
        assert modes == [("POSCTL", "failsafe")], modes
        assert shown == {POSCTL}
        assert mock.status()["mode"] == "POSCTL"


@pytest.mark.parametrize("obl", [6, 7])
def test_offboard_loss_terminate_and_disarm_cut_the_motors(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation,
        obl: int) -> None:
    """COM_OBL_RC_ACT 6 Terminate / 7 Disarm: the vehicle falls; after termination it cannot re-arm."""
    gcs = ground_station
    mock = start_paper(mock_autopilot_factory, gcs)
    set_int(gcs, "COM_OBL_RC_ACT", obl)
    take_off(gcs)
    fly_offboard(gcs)
    disarmed(gcs, timeout=10)
    gcs.wait("EXTENDED_SYS_STATE", 30, lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND)
    # It fell: down from 2.5 m within a second (a LAND would take 3.6 s at MPC_LAND_SPEED).
    lost, landed = mock.events("offboard_lost")[0], mock.events("landed")[-1]
    assert 0 < landed["t"] - lost["t"] < 1.5
    if obl == 6:
        hb = gcs.wait("HEARTBEAT")
        assert hb.system_status == M.MAV_STATE_FLIGHT_TERMINATION
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert gcs.set_mode(AUTO, HOLD) == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert mock.events("terminated")
    else:
        assert "failsafe" in mock.events("disarmed")[0]["reason"]


def test_rtl_climbs_to_rtl_return_alt(mock_autopilot_factory: Callable[..., MockAutopilot],
                                      ground_station: GroundStation) -> None:
    """navigator RTL: climb to RTL_RETURN_ALT (60 m by default) before flying home."""
    gcs = ground_station
    mock = start_paper(mock_autopilot_factory, gcs, speedup=10.0)
    assert set_float(gcs, "RTL_RETURN_ALT", 30.0) == 30.0
    take_off(gcs)
    # Away from home first, so that RTL flies back at the return altitude for seconds. Over home the
    # climb's top lasts an instant, which LOCAL_POSITION_NED (50 Hz of wall time at most: 5 Hz of
    # world time at speedup 10) missed by more than 0.5 m once on a loaded machine.
    fly_offboard(gcs, north_mps=5.0)
    gcs.pump_until(lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.x > AWAY_FROM_HOME_M,
                   send=lambda: gcs.velocity_setpoint(5.0, 0.0, 0.0), timeout=30.0,
                   what=f"{AWAY_FROM_HOME_M} m north of home")
    assert gcs.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
    # Every LOCAL_POSITION_NED (20 Hz) until disarmed, not the slot records: the climb's top may
    # fall between two slots.
    downs: list[float] = []
    gcs.wait(["LOCAL_POSITION_NED", "HEARTBEAT"], 120, lambda m: (
        downs.append(m.z) if m.get_type() == "LOCAL_POSITION_NED"
        else not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED))
    assert min(downs) == pytest.approx(-30.0, abs=0.5)
    assert min(r["down"] for r in mock.truth("slot")) >= -30.5  # the truth never went above it either


# --------------------------------------------------------------------------- battery
def test_battery_warnings_at_px4s_thresholds_and_low_battery_action(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation) -> None:
    """BAT_LOW_THR 15 %, BAT_CRIT_THR 7 %, BAT_EMERGEN_THR 5 % (lib/battery); COM_LOW_BAT_ACT 3."""
    gcs = ground_station
    mock = start_paper(mock_autopilot_factory, gcs, speedup=1.0, extra=["--bat1-capacity", "-1"])
    gcs.conn.mav.param_request_read_send(1, 1, b"BAT1_CAPACITY", -1)
    assert gcs.wait("PARAM_VALUE", condition=lambda m: m.param_id == "BAT1_CAPACITY").param_value == -1.0
    set_int(gcs, "COM_LOW_BAT_ACT", 3)
    take_off(gcs)
    for to, state, percent in [(0.14, M.MAV_BATTERY_CHARGE_STATE_LOW, (7, 15)),
                               (0.068, M.MAV_BATTERY_CHARGE_STATE_CRITICAL, (5, 7))]:
        assert mock.control({"fault": "battery_jump", "to": to})["ok"]
        status = gcs.wait("BATTERY_STATUS", condition=lambda m, s=state: m.charge_state == s)
        assert percent[0] <= status.battery_remaining <= percent[1]
    # Critical: return (the climb drains the rest of 7 % quickly); emergency: land where it is.
    gcs.wait("BATTERY_STATUS", condition=lambda m: m.charge_state == M.MAV_BATTERY_CHARGE_STATE_EMERGENCY)
    gcs.wait_mode(AUTO, LAND)
    assert [e["warning"] for e in mock.events("battery_warning")] == ["low", "critical", "emergency"]
    failsafes = [(e["to"], e["t"]) for e in mock.events("mode") if e["source"] == "failsafe"]
    critical, emergency = (e["t"] for e in mock.events("battery_warning")[1:])
    assert [to for to, _ in failsafes] == ["RTL", "LAND"]
    assert [t for _, t in failsafes] == pytest.approx([critical, emergency], abs=0.01)


# --------------------------------------------------------------------------- protocol surface
def test_empty_mission_ping_capabilities_param_and_statustext(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation) -> None:
    gcs = ground_station
    start_paper(mock_autopilot_factory, gcs)
    for mission_type in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
        gcs.drain()
        gcs.conn.mav.mission_request_list_send(1, 1, mission_type)
        count = gcs.wait("MISSION_COUNT", condition=lambda m, t=mission_type: m.mission_type == t)
        assert count.count == 0 and count.target_system == 255
    gcs.drain()
    gcs.conn.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_ALL)
    assert gcs.wait("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    gcs.drain()
    gcs.conn.mav.mission_count_send(1, 1, 0, M.MAV_MISSION_TYPE_MISSION)
    assert gcs.wait("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    gcs.drain()
    gcs.conn.mav.mission_count_send(1, 1, 3, M.MAV_MISSION_TYPE_MISSION)
    assert gcs.wait("MISSION_ACK").type == M.MAV_MISSION_NO_SPACE
    # PING with target 0/0 is a request: it comes back addressed to the sender (mavlink_receiver.cpp).
    gcs.drain()
    gcs.conn.mav.ping_send(123456, 7, 0, 0)
    pong = gcs.wait("PING")
    assert (pong.time_usec, pong.seq, pong.target_system, pong.target_component) == (123456, 7, 255, 190)
    gcs.drain()
    gcs.conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                   0, 0, 0, 0, 0, 0)
    caps = gcs.wait("AUTOPILOT_VERSION").capabilities
    assert caps & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert caps & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    # PARAM_SET out of the metadata's range: stored and answered, as PX4 does; flown clamped.
    gcs.drain()
    gcs.conn.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 500.0, M.MAV_PARAM_TYPE_REAL32)
    received = gcs.pump(1.0)
    values = [m for m in received if m.get_type() == "PARAM_VALUE" and m.param_id == "COM_OF_LOSS_T"]
    assert values and values[0].param_value == 500.0
    # Its STATUSTEXT is longer than 50 characters: chunks of 50 sharing one id, as PX4 sends them.
    texts = [m for m in received if m.get_type() == "STATUSTEXT" and m.id == (
        next(t.id for t in received if t.get_type() == "STATUSTEXT" and t.text.startswith("Param COM_OF")))]
    assert [t.chunk_seq for t in texts] == [0, 1]
    assert len(texts[0].text) == 50 and "flown as 60" in "".join(t.text for t in texts)
    # Not a number: refused, the old value answered.
    assert set_float(gcs, "COM_OF_LOSS_T", math.nan) == 500.0


# --------------------------------------------------------------------------- faults for the companion's tests
def test_battery_misreport_and_refuse_offboard_faults(mock_autopilot_factory: Callable[..., MockAutopilot],
                                                       ground_station: GroundStation) -> None:
    gcs = ground_station
    mock = start_paper(mock_autopilot_factory, gcs, speedup=2.0)
    take_off(gcs)
    # The monitor claims a full battery while the truth drains on.
    assert mock.control({"fault": "battery_jump", "to": 0.3})["ok"]
    assert mock.control({"fault": "battery_misreport", "to": 1.0, "duration_s": 30})["ok"]
    reported = gcs.wait("BATTERY_STATUS", condition=lambda m: m.battery_remaining == 100)
    assert reported.current_consumed == 0 and reported.charge_state == M.MAV_BATTERY_CHARGE_STATE_OK
    assert mock.status()["battery"] < 0.3
    # Two OFFBOARD requests refused, the third taken; the mode change says how long the stream ran.
    assert mock.control({"fault": "refuse_offboard", "times": 2})["ok"]
    gcs.pump(0.6, send=lambda: gcs.velocity_setpoint(0.0, 0.0, 0.0))
    results = []
    for _ in range(3):
        gcs.velocity_setpoint(0.0, 0.0, 0.0)
        results.append(gcs.set_mode(OFFBOARD))
    assert results == [M.MAV_RESULT_TEMPORARILY_REJECTED] * 2 + [M.MAV_RESULT_ACCEPTED]
    to_offboard = [e for e in mock.events("mode") if e["to"] == "OFFBOARD"]
    assert len(to_offboard) == 1 and to_offboard[0]["stream_s"] >= 1.0  # 0.6 s wall at speedup 2
