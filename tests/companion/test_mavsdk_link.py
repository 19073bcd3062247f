"""The MAVSDK link's commands are bounded by the companion, not by MAVSDK's retries.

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
from companion.vehicle.interface import COMMAND_ANSWER_S, VehicleError
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # after MAVLINK20, as the links import it
from pymavlink.dialects.v20 import common as mavlink

PX4_HOLD = 4 << 16 | 3 << 24  # AUTO.LOITER, px4_custom_mode.h


class NeverFinishing:
    """An autopilot that accepts everything at once, except DO_SET_MODE: only ever IN_PROGRESS."""

    def __init__(self, port: int) -> None:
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
                    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_HOLD, mavlink.MAV_STATE_STANDBY)
                beat = time.monotonic()
            message = self.link.recv_match(blocking=True, timeout=0.05)
            if message is None:
                continue
            if message.get_type() == "PARAM_REQUEST_READ":
                self.link.mav.param_value_send(b"BAT1_CAPACITY", 5000.0, mavlink.MAV_PARAM_TYPE_REAL32, 1, 0)
            elif message.get_type() == "COMMAND_LONG":
                finishing = message.command != mavlink.MAV_CMD_DO_SET_MODE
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
