"""Clients of the mock for its tests: a MAVSDK side, and a pymavlink ground station."""

from __future__ import annotations

import asyncio
import gc
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mock_autopilot import MockAutopilot

os.environ.setdefault("MAVLINK20", "1")
from mavsdk.asyncio import Mavsdk, System
from pymavlink import mavutil


@dataclass
class MavsdkSide:
    mavsdk: Mavsdk
    system: System
    mock: MockAutopilot
    connection: Any
    """MAVSDK's handle of the link (for `mavsdk.remove_connection`)."""


async def wait_flight_mode(tel: Any, mode: Any, within_s: float) -> None:
    """Wait until MAVSDK's telemetry reports `mode` (a mavsdk FlightMode)."""
    async def seen() -> None:
        async for current in tel.subscribe_flight_mode():
            if current == mode:
                return
    await asyncio.wait_for(seen(), within_s)


class GroundStation:
    """A pymavlink ground station (sysid 255) listening where the mock sends."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=190, dialect="common")

    def wait(self, kind: str | list[str], timeout: float = 10.0,
             condition: Callable[[Any], bool] | None = None) -> Any:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(type=kind, blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcSystem() == 1 and (condition is None or condition(msg)):
                return msg
        raise AssertionError(f"no {kind} within {timeout} s")

    def command(self, command: int, *params: float, timeout: float = 3.0) -> int:
        """COMMAND_LONG to 1/1; the ACK's result."""
        p = list(params) + [0.0] * (7 - len(params))
        # A full receive buffer would drop the ACK: read what is queued first.
        self.drain()
        self.conn.mav.command_long_send(1, 1, command, 0, *p)
        ack = self.wait("COMMAND_ACK", timeout, lambda m: m.command == command)
        return int(ack.result)

    def set_mode(self, main: int, sub: int = 0) -> int:
        return self.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, main, sub)

    def mode(self, timeout: float = 5.0) -> tuple[int, int, bool]:
        hb = self.wait("HEARTBEAT", timeout)
        return (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF, bool(hb.base_mode & 128)

    def wait_mode(self, main: int, sub: int = 0, timeout: float = 10.0) -> None:
        self.wait("HEARTBEAT", timeout,
                  lambda hb: (hb.custom_mode >> 16) & 0xFF == main and (hb.custom_mode >> 24) & 0xFF == sub)

    def velocity_setpoint(self, vn: float, ve: float, vd: float, mask: int = 3527, frame: int = 1) -> None:
        self.conn.mav.set_position_target_local_ned_send(0, 1, 1, frame, mask, 0, 0, 0, vn, ve, vd,
                                                         0, 0, 0, 0, 0)

    def position_setpoint(self, n: float, e: float, d: float) -> None:
        self.conn.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0b110111111000, n, e, d, 0, 0, 0,
                                                         0, 0, 0, 0, 0)

    def pump(self, seconds: float, send: Callable[[], None] | None = None, every: float = 0.05) -> list[Any]:
        """Receive for `seconds` (wall), calling `send` every `every` s; the messages from the mock."""
        received = []
        deadline = time.monotonic() + seconds
        next_send = time.monotonic()
        while time.monotonic() < deadline:
            if send is not None and time.monotonic() >= next_send:
                send()
                next_send += every
            msg = self.conn.recv_match(blocking=True, timeout=0.01)
            if msg is not None and msg.get_srcSystem() == 1:
                received.append(msg)
        return received

    def pump_until(self, condition: Callable[[Any], bool], send: Callable[[], None], timeout: float,
                   what: str) -> None:
        """`pump` in 0.1 s pieces, calling `send`, until a message from the mock meets `condition`."""
        deadline = time.monotonic() + timeout
        while not any(condition(m) for m in self.pump(0.1, send=send)):
            assert time.monotonic() < deadline, f"{what} not within {timeout} s"

    def drain(self) -> None:
        """Read and drop everything queued on the socket."""
        while self.conn.recv_match(blocking=False) is not None:
            pass

    def mock_address(self) -> tuple[str, int]:
        """Where the mock sends from (pymavlink's udpin learns it from the first datagram)."""
        self.wait("HEARTBEAT")
        return next(iter(self.conn.clients))

    def close(self) -> None:
        self.conn.close()


async def destroy_mavsdk(mavsdk: Mavsdk) -> None:
    """Destroy MAVSDK once no plugin can be destroyed beside it.

    A plugin's last reference may sit in a job of the loop's executor (the binding runs its blocking
    calls there); collected in that worker thread, its __del__ destroys it while `mavsdk.destroy()`
    runs here, and the native library aborts the whole test process. So the executor's jobs end
    first, plugins nobody holds are collected here, and only then is MAVSDK destroyed.
    """
    await asyncio.get_running_loop().shutdown_default_executor()
    gc.collect()
    mavsdk.destroy()
