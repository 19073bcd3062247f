"""Faults on request (control channel and --fault schedule) and the charging station's swap."""

from __future__ import annotations

import asyncio
import math
import subprocess
import sys
import time
from collections.abc import Callable

import pytest
from mock_autopilot import MockAutopilot
from mock_clients import GroundStation, MavsdkSide
from pymavlink import mavutil
from test_ground_station import AUTO, HOLD, POSCTL, start_mock, take_off

from policies.world.scenario import load

pytestmark = pytest.mark.slow  # real processes and a flight: seconds each
M = mavutil.mavlink
TINY = load("tiny")
SPEEDUP = 4.0


def test_link_drop_silences_both_ways(mock_autopilot_factory: Callable[..., MockAutopilot],
                                      ground_station: GroundStation) -> None:
    gcs = ground_station
    mock = start_mock(mock_autopilot_factory, gcs)
    assert mock.control({"fault": "link_drop", "duration_s": 2.0 * SPEEDUP})["ok"]
    gcs.pump(0.2)  # what was already on its way
    gcs.conn.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    silent = gcs.pump(1.5)
    assert silent == []
    gcs.wait("HEARTBEAT", timeout=2.0)
    assert mock.status()["armed"] is False  # the command sent during the drop never arrived
    drop = mock.events("fault")[0]
    assert drop["fault"] == "link_drop" and drop["duration_s"] == 2.0 * SPEEDUP


def test_gps_glitch_battery_unknown_and_jump(mock_autopilot_factory: Callable[..., MockAutopilot],
                                             ground_station: GroundStation) -> None:
    gcs = ground_station
    mock = start_mock(mock_autopilot_factory, gcs)
    north0 = TINY.flight.station_ned[0]
    assert mock.control({"fault": "gps_glitch", "north_m": 40, "east_m": -5, "duration_s": 8})["ok"]
    gcs.pump(0.1)
    jumped = gcs.wait("LOCAL_POSITION_NED")
    assert (jumped.x, jumped.y) == pytest.approx((north0 + 40, TINY.flight.station_ned[1] - 5))
    assert mock.status()["north"] == pytest.approx(north0)  # the vehicle itself did not move
    gcs.wait("LOCAL_POSITION_NED", timeout=5, condition=lambda m: abs(m.x - north0) < 1e-3)

    assert mock.control({"fault": "battery_unknown", "duration_s": 6})["ok"]
    gcs.pump(0.1)
    assert gcs.wait("BATTERY_STATUS").battery_remaining == -1
    health = gcs.wait("SYS_STATUS").onboard_control_sensors_health
    assert not health & M.MAV_SYS_STATUS_SENSOR_BATTERY and not health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED
    gcs.wait("BATTERY_STATUS", timeout=5, condition=lambda m: m.battery_remaining == 100)

    assert mock.control({"fault": "battery_jump", "to": 0.5})["ok"]
    gcs.pump(0.1)
    battery = gcs.wait("BATTERY_STATUS", condition=lambda m: m.battery_remaining != 100)
    assert (battery.battery_remaining, battery.current_consumed) == (50, 2500)
    jump = mock.events("fault")[-1]
    assert (jump["before"], jump["after"]) == (1.0, 0.5)
    assert mock.control({"fault": "battery_jump", "by": -0.4})["ok"]
    assert mock.status()["battery"] == pytest.approx(0.1)
    # Below the reserve the vehicle will not arm.
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_control_channel_refuses_bad_requests(mock_autopilot_factory: Callable[..., MockAutopilot],
                                              ground_station: GroundStation) -> None:
    mock = start_mock(mock_autopilot_factory, ground_station)
    reply = mock.control({"fault": "meteor"})
    assert not reply["ok"] and "unknown fault 'meteor'" in reply["error"]
    reply = mock.control({"fault": "link_drop", "duration_s": "long"})
    assert not reply["ok"] and "duration_s='long' is not a number" in reply["error"]
    reply = mock.control({"fault": "battery_jump"})
    assert not reply["ok"] and "exactly one of to=FRACTION or by=CHANGE" in reply["error"]
    reply = mock.control({"query": "teleport"})
    assert not reply["ok"] and "unknown query" in reply["error"]
    assert mock.status()["ok"] and mock.running


def test_scheduled_pilot_takeover(mock_autopilot_factory: Callable[..., MockAutopilot],
                                  ground_station: GroundStation) -> None:
    gcs = ground_station
    mock = start_mock(mock_autopilot_factory, gcs, faults=["12:pilot_takeover"])
    # The schedule runs on world time, the test on the (loaded) wall clock: a 3 m takeoff is over
    # 2.5 s of world time after arming, which leaves 9.5 (2.4 s of wall time) before the pilot comes;
    # the default 10 m climb, 7 s, left only 1.2 s of wall time for the test to arm.
    gcs.conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 3.0, M.MAV_PARAM_TYPE_REAL32)
    gcs.wait("PARAM_VALUE", condition=lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    take_off(gcs)
    gcs.wait_mode(POSCTL, timeout=10)
    event = mock.events("fault")[0]
    assert event["fault"] == "pilot_takeover" and 12.0 <= event["t"] < 12.5
    assert mock.events("mode")[-1]["source"] == "pilot"


def test_bad_fault_schedule_is_refused_at_start() -> None:
    command = [sys.executable, "-m", "sitl_mock", "--scenario", "tiny", "--fault", "x:link_drop"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert "--fault 'x:link_drop': start time 'x' is not a number" in result.stderr


@pytest.mark.mock(scenario="tiny", speedup=SPEEDUP)
async def test_mavsdk_sees_a_long_link_drop(mavsdk_mock: MavsdkSide) -> None:
    system, mock = mavsdk_mock.system, mavsdk_mock.mock
    assert await system.is_connected()
    # MAVSDK's timeout is 3 s of wall time: drop for 4.5 s of wall time.
    mock.control({"fault": "link_drop", "duration_s": 4.5 * SPEEDUP})
    t0 = time.monotonic()
    while await system.is_connected():
        assert time.monotonic() - t0 < 4.5, "MAVSDK never noticed the drop"
        await asyncio.sleep(0.1)
    while not await system.is_connected():
        assert time.monotonic() - t0 < 8.0, "MAVSDK never reconnected"
        await asyncio.sleep(0.1)


def test_station_swaps_the_battery_after_landing(mock_autopilot_factory: Callable[..., MockAutopilot],
                                                 ground_station: GroundStation) -> None:
    gcs = ground_station
    mock = start_mock(mock_autopilot_factory, gcs, speedup=5.0)
    gcs.conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 3.0, M.MAV_PARAM_TYPE_REAL32)
    gcs.wait("PARAM_VALUE", condition=lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    take_off(gcs)
    assert gcs.mode()[:2] == (AUTO, HOLD)
    assert gcs.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    gcs.wait("HEARTBEAT", timeout=20, condition=lambda hb: not hb.base_mode & 128)
    drained = gcs.wait("BATTERY_STATUS")
    assert drained.battery_remaining < 100
    gcs.wait("BATTERY_STATUS", timeout=20, condition=lambda m: m.battery_remaining == 100)
    swap = mock.events("battery_swapped")
    assert len(swap) == 1 and swap[0]["slots"] >= 1
    disarmed = mock.events("disarmed")[-1]["t"]
    # Docked during slot j: the swap ends slot j + N (the model's CH(g) is the N slots after docking).
    slot_s = TINY.uav.slot_s
    docked_slot = math.floor(disarmed / slot_s)
    assert swap[0]["t"] == pytest.approx((docked_slot + 1 + swap[0]["slots"]) * slot_s, abs=0.3)
    # One swap per visit: staying on the station swaps nothing more.
    gcs.pump(1.0)
    assert mock.status()["battery_swaps"] == 1
