"""`companion.vehicle.interface.Vehicle` on pymavlink: MAVLink 2, signed with a key file.

MAVSDK 4 cannot sign MAVLink (docs/mavlink-signing.md); pymavlink can. This link does for the
companion what `companion.vehicle.mavsdk_vehicle.MavsdkVehicle` does, the way MAVSDK does it: the
same messages are read (HEARTBEAT for mode and armed, EXTENDED_SYS_STATE for in air,
LOCAL_POSITION_NED for position and the autopilot's clock, BATTERY_STATUS read by
`companion.vehicle.battery`, HOME_POSITION), the same commands sent (COMPONENT_ARM_DISARM,
MIS_TAKEOFF_ALT then NAV_TAKEOFF, NAV_LAND, DO_SET_MODE to AUTO.LOITER or OFFBOARD), and the last
setpoint is re-sent at 20 Hz while offboard, as MAVSDK's offboard plugin does. pymavlink's sockets
block, so they are read on a thread of their own, which hands each message to the loop
(`call_soon_threadsafe`); the loop only sends (a datagram write), under a lock shared with the
reader because both touch the signing state.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import threading
import time
from collections.abc import AsyncIterator
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
# MAVLINK20 must be set before pymavlink is imported (else mavutil speaks MAVLink 1, which cannot sign).
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from companion.vehicle.anchor import Frame, Home
from companion.vehicle.battery import BatterySource
from companion.vehicle.clock import AutopilotClock
from companion.vehicle.feed import TelemetryFeed, stop_tasks
from companion.vehicle.interface import FlightMode, Setpoint, Telemetry, VehicleError

PX4_SYSTEM_ID = 1
COMPANION_COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
COMMAND_TIMEOUT_S = 1.0
COMMAND_RETRIES = 3
"""Tries of a command, each `COMMAND_TIMEOUT_S` (MAVSDK's): within `interface.COMMAND_ANSWER_S`."""
RESEND_S = 0.05
"""MAVSDK's offboard plugin re-sends the last setpoint every 50 ms (20 Hz)."""

log = logging.getLogger(__name__)

# PX4's custom_mode: main mode in bits 16-23, AUTO sub-mode in bits 24-31 (px4_custom_mode.h).
_MAIN_MODES = {1: FlightMode.MANUAL, 2: FlightMode.ALTCTL, 3: FlightMode.POSCTL, 6: FlightMode.OFFBOARD}
_AUTO_MODES = {1: FlightMode.READY, 2: FlightMode.TAKEOFF, 3: FlightMode.HOLD, 4: FlightMode.MISSION,
               5: FlightMode.RETURN_TO_LAUNCH, 6: FlightMode.LAND}
PX4_AUTO, PX4_OFFBOARD, PX4_AUTO_LOITER = 4, 6, 3
_IN_AIR_STATES = {mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_TAKEOFF,
                  mavlink.MAV_LANDED_STATE_LANDING}
_VELOCITY_MASK = 0b0000_1001_1100_0111  # ignore position, acceleration, yaw rate
_POSITION_MASK = 0b0000_1001_1111_1000  # ignore velocity, acceleration, yaw rate


def pymavlink_url(url: str) -> tuple[str, int]:
    """A MAVSDK connection URL (checked by `companion.vehicle.connection_url`) as pymavlink spells it."""
    scheme, _, rest = url.partition("://")
    if scheme == "serial":
        device, _, baud = rest.rpartition(":") if rest.count(":") else (rest, "", "")
        return (device, int(baud)) if baud.isdigit() else (rest, 57600)
    return {"udpin": "udpin:", "udpout": "udpout:", "tcpin": "tcpin:", "tcpout": "tcp:"}[scheme] + rest, 57600


def flight_mode(custom_mode: int) -> FlightMode:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == PX4_AUTO:
        return _AUTO_MODES.get(sub, FlightMode.OTHER)
    return _MAIN_MODES.get(main, FlightMode.OTHER)


def _nan_if(value: float, unknown: float, scale: float) -> float:
    return math.nan if value == unknown else value * scale


class PymavlinkVehicle:
    """A PX4 (or the mock) over a pymavlink link, signed with `signing_key`."""

    def __init__(self, signing_key: bytes, system_id: int = PX4_SYSTEM_ID) -> None:
        self.system_id = system_id
        self._key = signing_key
        self._conn: Any = None
        self._send_lock = threading.Lock()
        self._reader: threading.Thread | None = None
        self._stop = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._heartbeat = asyncio.Event()
        self._autopilot_component: int | None = None
        self._ignored: set[int] = set()
        self._refused = 0
        self._acks: dict[int, asyncio.Future[int]] = {}
        self._params: dict[str, asyncio.Future[float]] = {}
        self._battery = BatterySource()  # BAT1_CAPACITY, and which reading the charge comes from
        self._feed = TelemetryFeed()  # the raw pieces, folded into snapshots handed on
        self.clock = AutopilotClock()
        self._prearm_ok = False
        self._setpoint: Any = None  # the last setpoint message, re-sent while offboard
        self._setpoint_sent_s = 0.0
        self._was_offboard = False

    # -- link ------------------------------------------------------------------------------------
    async def connect(self, url: str, timeout_s: float = 20.0) -> None:
        self._loop = asyncio.get_running_loop()
        device, baud = pymavlink_url(url)
        try:
            self._conn = mavutil.mavlink_connection(
                device, baud=baud, source_system=PX4_SYSTEM_ID, source_component=COMPANION_COMPONENT_ID,
                dialect="common", autoreconnect=True)
        except OSError as exc:
            raise VehicleError(f"cannot open {url}: {exc}") from exc
        self._conn.setup_signing(self._key, sign_outgoing=True)
        self._reader = threading.Thread(target=self._read, name="pymavlink-reader", daemon=True)
        self._reader.start()
        self._tasks.append(asyncio.ensure_future(self._beat()))
        try:
            await asyncio.wait_for(self._heartbeat.wait(), timeout_s)
        except TimeoutError:
            others = f" (heard system {', '.join(map(str, sorted(self._ignored)))})" if self._ignored else ""
            bad = (f"; {self._refused} messages refused for a bad or missing signature (another key?)"
                   if self._refused else "")
            raise VehicleError(f"no autopilot with system id {self.system_id} on {url} within "
                               f"{timeout_s:g} s{others}{bad}") from None
        self._tasks.append(asyncio.ensure_future(self._resend_setpoints()))
        try:
            self._battery.capacity_mah = await self._param("BAT1_CAPACITY")
        except VehicleError as exc:
            log.info("BAT1_CAPACITY unavailable (%s); battery read from battery_remaining (1 %% steps)", exc)
        try:
            # PX4 streams BATTERY_STATUS at 1 Hz, a whole slot: ask for 10 Hz (as MavsdkVehicle does).
            await self._command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, "battery rate",
                                     mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 100_000)
        except VehicleError as exc:
            log.info("could not raise the battery rate: %s", exc)

    def _read(self) -> None:
        """The reader thread: blocking reads, each message handed to the loop."""
        assert self._loop is not None
        while not self._stop.is_set():
            try:
                if not self._conn.select(0.2):
                    continue
                while True:
                    with self._send_lock:
                        msg = self._conn.recv_msg()
                    if msg is None:
                        break
                    self._loop.call_soon_threadsafe(self._on_message, msg)
            except RuntimeError:  # the loop closed under us
                return
            except Exception:  # a broken datagram or socket error must not end the link
                if self._stop.is_set():
                    return
                log.debug("pymavlink read failed", exc_info=True)
                self._stop.wait(0.05)

    def _send(self, msg: Any) -> None:
        with self._send_lock:
            self._conn.mav.send(msg)

    async def _beat(self) -> None:
        while True:
            with contextlib.suppress(OSError):
                self._send(self._conn.mav.heartbeat_encode(
                    mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                    mavlink.MAV_STATE_ACTIVE))
            await asyncio.sleep(1.0)

    # -- what comes in -----------------------------------------------------------------------------
    def _on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            if "signature" in str(getattr(msg, "reason", "")):
                self._refused += 1  # a wrong key, or an unsigned sender: dropped, as PX4 drops them
            return
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if sysid != self.system_id:
            if sysid not in self._ignored and kind == "HEARTBEAT":
                self._ignored.add(sysid)
                log.warning("ignoring system %d on the link (flying only --system-id %d)", sysid,
                            self.system_id)
            return
        try:
            handler = getattr(self, f"_on_{kind.lower()}", None)
            if handler is not None:
                handler(msg, compid)
        except (ValueError, TypeError, AttributeError):  # a malformed message must not end the link
            log.warning("malformed %s %r", kind, msg)

    def _on_heartbeat(self, msg: Any, compid: int) -> None:
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID or msg.type == mavlink.MAV_TYPE_GCS:
            return
        if self._autopilot_component is None:
            self._autopilot_component = compid
        elif compid != self._autopilot_component:
            return
        self._heartbeat.set()
        mode = (flight_mode(int(msg.custom_mode))
                if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else FlightMode.OTHER)
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if mode == FlightMode.OFFBOARD:
            self._was_offboard = True
        elif self._was_offboard:
            # Someone else (the pilot, a failsafe) took the vehicle out of OFFBOARD: stop streaming,
            # as MAVSDK's offboard plugin does.
            self._was_offboard = False
            self._setpoint = None
        parts = self._feed.parts
        if (mode, armed) != (parts.mode, parts.armed):
            parts.mode, parts.armed = mode, armed
            self._feed.publish()

    def _on_extended_sys_state(self, msg: Any, _compid: int) -> None:
        if msg.landed_state in _IN_AIR_STATES:
            in_air = True
        elif msg.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND:
            in_air = False
        else:
            return
        if in_air != self._feed.parts.in_air:
            self._feed.parts.in_air = in_air
            self._feed.publish()

    def _on_sys_status(self, msg: Any, _compid: int) -> None:
        prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
        self._prearm_ok = not (msg.onboard_control_sensors_present & prearm) or bool(
            msg.onboard_control_sensors_health & prearm)

    def _on_local_position_ned(self, msg: Any, _compid: int) -> None:
        parts = self._feed.parts
        parts.time_s = float(msg.time_boot_ms) / 1000.0
        parts.position = (float(msg.x), float(msg.y), float(msg.z), float(msg.vx), float(msg.vy),
                          float(msg.vz))
        self.clock.observe(parts.time_s, time.monotonic())
        self._feed.publish()

    def _on_home_position(self, msg: Any, _compid: int) -> None:
        self._feed.home = Home(msg.latitude / 1e7, msg.longitude / 1e7, float(msg.x), float(msg.y))

    def _on_battery_status(self, msg: Any, _compid: int) -> None:
        # MAVSDK's units and unknowns: -1 mAh, -1 %, -1 cA mean unknown.
        reading = self._battery.read(_nan_if(msg.current_consumed, -1, 1e-3),
                                     _nan_if(msg.battery_remaining, -1, 1.0),
                                     _nan_if(msg.current_battery, -1, 1e-2))
        self._feed.publish_battery(reading, self.clock.now() if self.clock.started else math.nan)

    def _on_command_ack(self, msg: Any, _compid: int) -> None:
        waiting = self._acks.get(int(msg.command))
        if waiting is not None and not waiting.done() and msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
            waiting.set_result(int(msg.result))

    def _on_param_value(self, msg: Any, _compid: int) -> None:
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else str(msg.param_id)
        waiting = self._params.get(name)
        if waiting is not None and not waiting.done():
            waiting.set_result(float(msg.param_value))

    def _on_statustext(self, msg: Any, _compid: int) -> None:
        log.info("autopilot: %s", msg.text)

    async def home(self, timeout_s: float = 15.0) -> Home:
        return await self._feed.wait_home(timeout_s)

    def set_frame(self, frame: Frame) -> None:
        self._feed.set_frame(frame)

    async def wait_healthy(self, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not (self._prearm_ok and self._feed.has_position()):
            if time.monotonic() > deadline:
                raise VehicleError(f"the autopilot did not report healthy within {timeout_s:g} s")
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._feed.wait_change(), 0.2)

    # -- commands ----------------------------------------------------------------------------------
    async def _command_long(self, command: int, what: str, *params: float) -> None:
        """COMMAND_LONG until ACKed (MAVSDK's retries: 3 tries); VehicleError unless ACCEPTED."""
        p = [*params, *([math.nan] * (7 - len(params)))] if params else [math.nan] * 7
        loop = asyncio.get_running_loop()
        for attempt in range(COMMAND_RETRIES):
            future: asyncio.Future[int] = loop.create_future()
            self._acks[command] = future
            self._send(self._conn.mav.command_long_encode(
                self.system_id, self._autopilot_component or 1, command, attempt, *p))
            try:
                result = await asyncio.wait_for(future, COMMAND_TIMEOUT_S)
            except TimeoutError:
                continue
            finally:
                self._acks.pop(command, None)
            if result != mavlink.MAV_RESULT_ACCEPTED:
                results = mavlink.enums["MAV_RESULT"]
                name = results[result].name if result in results else str(result)
                raise VehicleError(f"{what} failed: {name}")
            return
        raise VehicleError(f"{what} failed: no COMMAND_ACK after {COMMAND_RETRIES} tries")

    async def _param(self, name: str) -> float:
        future: asyncio.Future[float] = asyncio.get_running_loop().create_future()
        self._params[name] = future
        try:
            for _ in range(COMMAND_RETRIES):
                self._send(self._conn.mav.param_request_read_encode(
                    self.system_id, self._autopilot_component or 1, name.encode(), -1))
                with contextlib.suppress(TimeoutError):
                    return await asyncio.wait_for(asyncio.shield(future), COMMAND_TIMEOUT_S)
            raise VehicleError(f"no PARAM_VALUE for {name}")
        finally:
            self._params.pop(name, None)

    async def _set_param(self, name: str, value: float) -> None:
        future: asyncio.Future[float] = asyncio.get_running_loop().create_future()
        self._params[name] = future
        try:
            for _ in range(COMMAND_RETRIES):
                self._send(self._conn.mav.param_set_encode(
                    self.system_id, self._autopilot_component or 1, name.encode(), value,
                    mavlink.MAV_PARAM_TYPE_REAL32))
                with contextlib.suppress(TimeoutError):
                    echoed = await asyncio.wait_for(asyncio.shield(future), COMMAND_TIMEOUT_S)
                    if not math.isclose(echoed, value, rel_tol=1e-6, abs_tol=1e-6):
                        raise VehicleError(f"{name} set to {value:g} reads back {echoed:g}")
                    return
            raise VehicleError(f"no PARAM_VALUE for {name}")
        finally:
            self._params.pop(name, None)

    async def _set_mode(self, main: int, sub: int, what: str) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self._feed.parts.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        await self._command_long(mavlink.MAV_CMD_DO_SET_MODE, what, base, main, sub)

    async def arm(self) -> None:
        await self._command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, "arm", 1.0, 0.0)

    async def takeoff(self, altitude_m: float) -> None:
        try:
            await self._set_param("MIS_TAKEOFF_ALT", float(altitude_m))
        except VehicleError as exc:  # an autopilot without the parameter takes off to its own default
            log.warning("could not set the takeoff altitude to %.1f m: %s", altitude_m, exc)
        await self._command_long(mavlink.MAV_CMD_NAV_TAKEOFF, "takeoff")

    async def land(self) -> None:
        self._setpoint = None
        await self._command_long(mavlink.MAV_CMD_NAV_LAND, "land")

    async def hold(self) -> None:
        self._setpoint = None
        await self._set_mode(PX4_AUTO, PX4_AUTO_LOITER, "hold")

    async def start_offboard(self, first: Setpoint) -> None:
        # PX4 refuses OFFBOARD unless a setpoint is already streaming.
        await self.set_velocity_ned(first)
        await self._set_mode(PX4_OFFBOARD, 0, "offboard start")

    def _target(self, type_mask: int, position: tuple[float, float, float],
                velocity: tuple[float, float, float], yaw_deg: float) -> Any:
        return self._conn.mav.set_position_target_local_ned_encode(
            int(time.monotonic() * 1000) & 0xFFFFFFFF, self.system_id, self._autopilot_component or 1,
            mavlink.MAV_FRAME_LOCAL_NED, type_mask, *position, *velocity, 0.0, 0.0, 0.0,
            math.radians(yaw_deg), 0.0)

    def _stream(self, msg: Any) -> None:
        try:
            self._send(msg)
        except OSError as exc:
            raise VehicleError(f"setpoint failed: {exc}") from exc
        self._setpoint = msg
        self._setpoint_sent_s = time.monotonic()

    async def set_velocity_ned(self, setpoint: Setpoint) -> None:
        velocity = (setpoint.north_mps, setpoint.east_mps, setpoint.down_mps)
        self._stream(self._target(_VELOCITY_MASK, (0.0, 0.0, 0.0), velocity, setpoint.yaw_deg))

    async def set_position_ned(self, north_m: float, east_m: float, down_m: float, yaw_deg: float) -> None:
        north_m, east_m = self._feed.frame.to_local(north_m, east_m)
        self._stream(self._target(_POSITION_MASK, (north_m, east_m, down_m), (0.0, 0.0, 0.0), yaw_deg))

    def stop_setpoints(self) -> None:
        self._setpoint = None  # nothing left to re-send

    async def _resend_setpoints(self) -> None:
        while True:
            await asyncio.sleep(RESEND_S)
            if self._setpoint is not None and time.monotonic() - self._setpoint_sent_s >= RESEND_S:
                with contextlib.suppress(OSError):
                    self._send(self._setpoint)
                self._setpoint_sent_s = time.monotonic()

    # -- telemetry ---------------------------------------------------------------------------------
    def telemetry(self) -> AsyncIterator[Telemetry]:
        return self._feed.snapshots()

    def latest(self) -> Telemetry | None:
        return self._feed.latest()

    async def close(self) -> None:
        await stop_tasks(self._tasks)
        self._stop.set()
        if self._reader is not None:
            await asyncio.get_running_loop().run_in_executor(None, self._reader.join, 2.0)
            self._reader = None
        if self._conn is not None:
            with contextlib.suppress(Exception):
                self._conn.close()
            self._conn = None
