"""The MAVSDK link's commands are bounded by the companion, not by MAVSDK's retries; its offboard
plugin's re-sends stop on `stop_setpoints` without a mode command.

A real MAVLink autopilot on a real socket (pymavlink, in a thread) that heartbeats as PX4 and
answers every mode change with MAV_RESULT_IN_PROGRESS and nothing after: MAVSDK itself would wait
10 s for the end of it (an autopilot lost mid-command has kept it waiting for minutes).
"""

from __future__ import annotations

import asyncio
import os
import threading
import time
from collections.abc import Iterator

import pytest

from companion.ports import free_port
from companion.vehicle.interface import COMMAND_ANSWER_S, Setpoint, VehicleError
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # after MAVLINK20, as the links import it
from pymavlink.dialects.v20 import common as mavlink

PX4_HOLD = 4 << 16 | 3 << 24  # AUTO.LOITER, px4_custom_mode.h
PX4_OFFBOARD = 6 << 16


class NeverFinishing:
    """An autopilot that accepts everything at once, except DO_SET_MODE: only ever IN_PROGRESS."""

    def __init__(self, port: int, mode: int = PX4_HOLD) -> None:
        self.mode = mode
        self.setpoints = 0
        self.mode_commands = 0
        self.link = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                               source_component=1, dialect="common")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        beat = 0.0
        while not self._stop.is_set():
            if time.monotonic() - beat >= 0.2:
                self.link.mav.heartbeat_send(
                    mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.mode, mavlink.MAV_STATE_STANDBY)
                beat = time.monotonic()
            message = self.link.recv_match(blocking=True, timeout=0.05)
            if message is None:
                continue
            if message.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                self.setpoints += 1
            elif message.get_type() == "PARAM_REQUEST_READ":
                self.link.mav.param_value_send(b"BAT1_CAPACITY", 5000.0, mavlink.MAV_PARAM_TYPE_REAL32, 1, 0)
            elif message.get_type() == "COMMAND_LONG":
                finishing = message.command != mavlink.MAV_CMD_DO_SET_MODE
                self.mode_commands += not finishing
                result = mavlink.MAV_RESULT_ACCEPTED if finishing else mavlink.MAV_RESULT_IN_PROGRESS
                self.link.mav.command_ack_send(message.command, result, 0, 0, message.get_srcSystem(),
                                               message.get_srcComponent())

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.link.close()


@pytest.fixture
def port() -> Iterator[int]:
    port = free_port()
    autopilot = NeverFinishing(port)
    yield port
    autopilot.stop()


async def test_a_command_the_autopilot_never_finishes_fails_within_the_companions_bound(port: int) -> None:
    vehicle = MavsdkVehicle()
    try:
        await vehicle.connect(f"udpin://0.0.0.0:{port}", timeout_s=15.0)
        started = time.monotonic()
        with pytest.raises(VehicleError, match=f"hold failed: no answer from the autopilot within "
                                               f"{COMMAND_ANSWER_S:g} s"):
            await vehicle.hold()
        # MAVSDK alone would have answered TIMEOUT after 10 s.
        assert time.monotonic() - started < COMMAND_ANSWER_S + 2.0
        # Nothing is left waiting in the default executor, which asyncio.run joins on the way out.
        await asyncio.wait_for(asyncio.get_running_loop().shutdown_default_executor(), 1.0)
    finally:
        closing = time.monotonic()
        await vehicle.close()
        assert time.monotonic() - closing < 2.0


async def test_stop_setpoints_ends_the_plugins_re_sends_without_a_mode_command() -> None:
    """MAVSDK's offboard plugin re-sends the last setpoint at 20 Hz while the autopilot shows OFFBOARD;
    `stop_setpoints` silences it (its own `stop` would command HOLD), and a later setpoint streams again."""
    port = free_port()
    autopilot = NeverFinishing(port, mode=PX4_OFFBOARD)
    vehicle = MavsdkVehicle()
    try:
        await vehicle.connect(f"udpin://0.0.0.0:{port}", timeout_s=15.0)

        async def re_sent(count: int) -> None:
            deadline = time.monotonic() + 10.0
            while autopilot.setpoints < count:
                assert time.monotonic() < deadline, f"{autopilot.setpoints} setpoints, not {count}"
                await asyncio.sleep(0.01)

        await vehicle.set_velocity_ned(Setpoint(1.0, 0.0, 0.0, 0.0))  # one setpoint, then the re-sends
        await re_sent(10)
        vehicle.stop_setpoints()
        await asyncio.sleep(0.2)  # one in flight at the stop may still arrive
        stopped_at = autopilot.setpoints
        await asyncio.sleep(1.0)  # 20 re-sends' worth
        assert autopilot.setpoints == stopped_at
        assert autopilot.mode_commands == 0
        await vehicle.set_velocity_ned(Setpoint(0.0, 1.0, 0.0, 0.0))
        await re_sent(stopped_at + 10)
    finally:
        await vehicle.close()
        autopilot.stop()
