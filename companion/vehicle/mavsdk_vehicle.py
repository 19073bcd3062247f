"""`companion.vehicle.interface.Vehicle` on MAVSDK 4 (`mavsdk.asyncio`, the native binding).

Telemetry arrives on MAVSDK's callback thread as several streams (position and velocity, battery,
flight mode, armed, in air); this module folds them into one `Telemetry` snapshot. The autopilot's
clock comes from LOCAL_POSITION_NED's `time_boot_ms`, read raw through MAVSDK's MavlinkDirect plugin,
so position and time come from the same message; HOME_POSITION comes the same way (MAVSDK's own home
has no local x/y). Positions are handed on in the scenario's frame once `set_frame` anchored it
(`companion.vehicle.anchor`). Only the autopilot with the pinned system id is flown.

Every command waits for the autopilot's answer through MAVSDK's callback (`*_async`), for at most
`interface.COMMAND_ANSWER_S`, and never in a thread: the asyncio wrapper runs its blocking calls in
the loop's default executor, whose threads the process waits for on exit, and MAVSDK's own retries
do not always end (an IN_PROGRESS acknowledgement makes it wait 10 s; an offboard start sent as the
autopilot vanished kept a stopped companion alive for minutes).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import threading
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any, TypeVar

import mavsdk
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw, VelocityNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode as MavsdkFlightMode
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from companion.vehicle.anchor import Frame, Home
from companion.vehicle.battery import BatterySource
from companion.vehicle.clock import AutopilotClock
from companion.vehicle.feed import TelemetryFeed, stop_tasks
from companion.vehicle.interface import COMMAND_ANSWER_S, FlightMode, Setpoint, Telemetry, VehicleError

PX4_SYSTEM_ID = 1
"""PX4's MAV_SYS_ID default."""
T = TypeVar("T")

log = logging.getLogger(__name__)
mavsdk_log = logging.getLogger("mavsdk")

_MODES = {
    MavsdkFlightMode.UNKNOWN: FlightMode.UNKNOWN,
    MavsdkFlightMode.READY: FlightMode.READY,
    MavsdkFlightMode.TAKEOFF: FlightMode.TAKEOFF,
    MavsdkFlightMode.HOLD: FlightMode.HOLD,
    MavsdkFlightMode.MISSION: FlightMode.MISSION,
    MavsdkFlightMode.RETURN_TO_LAUNCH: FlightMode.RETURN_TO_LAUNCH,
    MavsdkFlightMode.LAND: FlightMode.LAND,
    MavsdkFlightMode.OFFBOARD: FlightMode.OFFBOARD,
    MavsdkFlightMode.MANUAL: FlightMode.MANUAL,
    MavsdkFlightMode.ALTCTL: FlightMode.ALTCTL,
    MavsdkFlightMode.POSCTL: FlightMode.POSCTL,
}

_LOG_LEVELS = {0: logging.DEBUG, 1: logging.INFO, 2: logging.WARNING, 3: logging.ERROR}
_logs_routed = False


def route_mavsdk_logs() -> None:
    """Send MAVSDK's own log lines into Python logging (else it prints them to stdout)."""
    global _logs_routed
    if _logs_routed:
        return

    def on_line(level: Any, message: str, file: str | None, line: int) -> bool:
        mavsdk_log.log(_LOG_LEVELS.get(int(level), logging.INFO), "%s", message)
        return True  # True: MAVSDK does not print it itself

    mavsdk.log_subscribe(on_line)
    _logs_routed = True


class MavsdkVehicle:
    """A PX4 (or the mock) seen through MAVSDK."""

    def __init__(self, system_id: int = PX4_SYSTEM_ID) -> None:
        self.system_id = system_id
        self._battery = BatterySource()  # BAT1_CAPACITY, and which reading the charge comes from
        self._mavsdk: Mavsdk | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._plugins: list[Any] = []  # destroyed before MAVSDK itself (see close)
        self._feed = TelemetryFeed()  # the raw pieces, folded into snapshots handed on
        self.clock = AutopilotClock()  # stamps what comes without a time of its own (BATTERY_STATUS)
        self._blocking_calls: list[threading.Thread] = []  # see _in_daemon_thread
        self._system: Any = None
        self._offboard: OffboardAsync | None = None
        """MAVSDK's offboard plugin, while it may send (it re-sends the last setpoint at 20 Hz)."""

    # -- link ------------------------------------------------------------------------------------
    async def connect(self, url: str, timeout_s: float = 20.0) -> None:
        route_mavsdk_logs()
        self._mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
        await self._mavsdk.add_any_connection(url)
        system = self._system = await self._pinned_autopilot(url, timeout_s)
        self._telemetry = TelemetryAsync(system)
        self._action = ActionAsync(system)
        self._offboard = OffboardAsync(system)
        self._param = ParamAsync(system)
        self._direct = MavlinkDirectAsync(system)
        self._plugins = [self._telemetry, self._action, self._offboard, self._param, self._direct]
        self._watch(self._follow_local_position())
        self._watch(self._follow_home())
        self._watch(self._follow(self._telemetry.subscribe_battery(), self._on_battery))
        self._watch(self._follow(self._telemetry.subscribe_flight_mode(), self._on_mode))
        self._watch(self._follow(self._telemetry.subscribe_armed(), self._on_armed))
        self._watch(self._follow(self._telemetry.subscribe_in_air(), self._on_in_air))
        try:
            param = self._param._plugin
            capacity = await self._in_daemon_thread(lambda: param.get_param_float("BAT1_CAPACITY"), 3.0)
            # PX4 ships -1 (unknown): then only battery_remaining is a charge (companion.vehicle.battery).
            self._battery.capacity_mah = float(capacity)
        except Exception as exc:  # any failure means: read the integer percent instead
            log.info("BAT1_CAPACITY unavailable (%s); battery read from battery_remaining (1 %% steps)", exc)
            self._battery.capacity_mah = None
        try:
            # PX4 streams BATTERY_STATUS at 1 Hz, a whole slot: ask for more (the mock caps it on the wall).
            telemetry = self._telemetry._plugin
            await self._answered("battery rate", lambda done: telemetry.set_rate_battery_async(10.0, done))
        except VehicleError as exc:  # the default rate still works, with the extrapolation below
            log.info("could not raise the battery rate: %s", exc)

    async def _pinned_autopilot(self, url: str, timeout_s: float) -> Any:
        """The autopilot with `system_id`; others heartbeating on the link are named and ignored."""
        assert self._mavsdk is not None
        deadline = time.monotonic() + timeout_s
        ignored: set[int] = set()
        while time.monotonic() < deadline:
            for system in await self._mavsdk.get_systems():
                sysid = await system.get_system_id()
                if sysid == self.system_id and await system.has_autopilot():
                    return system
                if sysid not in ignored:
                    ignored.add(sysid)
                    log.warning("ignoring system %d on the link (flying only --system-id %d)", sysid,
                                self.system_id)
            await asyncio.sleep(0.1)
        others = f" (heard system {', '.join(map(str, sorted(ignored)))})" if ignored else ""
        raise VehicleError(f"no autopilot with system id {self.system_id} on {url} within "
                           f"{timeout_s:g} s{others}")

    def _watch(self, coro: Awaitable[None]) -> None:
        self._tasks.append(asyncio.ensure_future(coro))

    async def _follow(self, stream: AsyncIterator[Any], on_item: Callable[[Any], None]) -> None:
        async for item in stream:
            try:
                on_item(item)
            except Exception:  # a malformed item must not end the stream
                log.exception("bad telemetry item %r", item)

    async def _follow_local_position(self) -> None:
        async for message in self._direct.subscribe_message("LOCAL_POSITION_NED"):
            try:
                f = json.loads(message.fields_json)
                time_s = float(f["time_boot_ms"]) / 1000.0
                x, y, z, vx, vy, vz = (float(f[k]) for k in ("x", "y", "z", "vx", "vy", "vz"))
                self._feed.parts.time_s, self._feed.parts.position = time_s, (x, y, z, vx, vy, vz)
                self.clock.observe(time_s, time.monotonic())
            except (ValueError, KeyError, TypeError):
                log.warning("malformed LOCAL_POSITION_NED %r", message.fields_json)
                continue
            self._feed.publish()

    async def _follow_home(self) -> None:
        async for message in self._direct.subscribe_message("HOME_POSITION"):
            try:
                f = json.loads(message.fields_json)
                self._feed.home = Home(float(f["latitude"]) / 1e7, float(f["longitude"]) / 1e7,
                                  float(f["x"]), float(f["y"]))
            except (ValueError, KeyError, TypeError):
                log.warning("malformed HOME_POSITION %r", message.fields_json)

    async def home(self, timeout_s: float = 15.0) -> Home:
        """HOME_POSITION as the autopilot last sent it (PX4 sends it once it has a position)."""
        return await self._feed.wait_home(timeout_s)

    def set_frame(self, frame: Frame) -> None:
        self._feed.set_frame(frame)  # the newest snapshot, in the new frame

    def _on_battery(self, battery: Any) -> None:
        reading = self._battery.read(float(battery.capacity_consumed_ah), float(battery.remaining_percent),
                                     float(battery.current_battery_a))
        self._feed.publish_battery(reading, self.clock.now() if self.clock.started else math.nan)

    def _on_mode(self, mode: Any) -> None:
        self._feed.parts.mode = _MODES.get(mode, FlightMode.OTHER)
        self._feed.publish()

    def _on_armed(self, armed: bool) -> None:
        self._feed.parts.armed = bool(armed)
        self._feed.publish()

    def _on_in_air(self, in_air: bool) -> None:
        self._feed.parts.in_air = bool(in_air)
        self._feed.publish()

    async def wait_healthy(self, timeout_s: float = 30.0) -> None:
        async def healthy() -> None:
            async for health in self._telemetry.subscribe_health():
                if health.is_armable and health.is_local_position_ok:
                    return

        try:
            await asyncio.wait_for(healthy(), timeout_s)
            await asyncio.wait_for(self._first_position(), timeout_s)
        except TimeoutError:
            raise VehicleError(f"the autopilot did not report healthy within {timeout_s:g} s") from None

    async def _first_position(self) -> None:
        while not self._feed.has_position():
            await self._feed.wait_change()

    # -- commands ------------------------------------------------------------------------------------
    async def _answered(self, what: str, send: Callable[[Callable[[Any, Any], None]], None]) -> None:
        """Send a command through MAVSDK's `*_async` call and wait, at most `COMMAND_ANSWER_S`, for the
        result it hands its callback (on MAVSDK's thread); VehicleError unless SUCCESS."""
        loop = asyncio.get_running_loop()
        answer: asyncio.Future[Any] = loop.create_future()

        def on_answer(result: Any, _user_data: Any) -> None:
            with contextlib.suppress(RuntimeError):  # the loop has closed: nobody waits any more
                loop.call_soon_threadsafe(_settle, answer, result, None)

        try:
            send(on_answer)
        except Exception as exc:  # a plugin already destroyed, a refused argument
            raise VehicleError(f"{what} failed: {exc}") from exc
        try:
            result = await asyncio.wait_for(answer, COMMAND_ANSWER_S)
        except TimeoutError:
            raise VehicleError(f"{what} failed: no answer from the autopilot within "
                               f"{COMMAND_ANSWER_S:g} s") from None
        if getattr(result, "name", None) != "SUCCESS":
            raise VehicleError(f"{what} failed: {getattr(result, 'name', result)}")

    async def _in_daemon_thread(self, call: Callable[[], T], timeout_s: float) -> T:
        """A blocking MAVSDK call with no `*_async` form, on a daemon thread: the process's exit does not
        wait for it, as it would for the loop's default executor."""
        loop = asyncio.get_running_loop()
        answer: asyncio.Future[T] = loop.create_future()

        def run() -> None:
            try:
                outcome: tuple[Any, BaseException | None] = (call(), None)
            except Exception as exc:
                outcome = (None, exc)
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(_settle, answer, *outcome)

        thread = threading.Thread(target=run, name="mavsdk-call", daemon=True)
        self._blocking_calls = [t for t in self._blocking_calls if t.is_alive()] + [thread]
        thread.start()
        return await asyncio.wait_for(answer, timeout_s)

    async def arm(self) -> None:
        action = self._action._plugin
        await self._answered("arm", action.arm_async)

    async def takeoff(self, altitude_m: float) -> None:
        action = self._action._plugin
        try:
            await self._answered("takeoff altitude",
                                 lambda done: action.set_takeoff_altitude_async(float(altitude_m), done))
        except VehicleError as exc:  # an autopilot without the parameter takes off to its own default
            log.warning("could not set the takeoff altitude to %.1f m: %s", altitude_m, exc)
        await self._answered("takeoff", action.takeoff_async)

    async def land(self) -> None:
        await self._answered("land", self._action._plugin.land_async)

    async def hold(self) -> None:
        await self._answered("hold", self._action._plugin.hold_async)

    async def start_offboard(self, first: Setpoint) -> None:
        # PX4 (and MAVSDK) refuse OFFBOARD unless a setpoint is already streaming.
        await self.set_velocity_ned(first)
        await self._answered("offboard start", self._offboard_plugin().start_async)

    async def set_velocity_ned(self, setpoint: Setpoint) -> None:
        # The binding's call only queues a MAVLink message (no wait for an answer), so it is made here,
        # on the loop, rather than through the asyncio wrapper's executor: a thread hop per setpoint
        # costs CPU at 25-250 Hz and lets a busy pool delay the stream.
        try:
            self._offboard_plugin().set_velocity_ned(VelocityNedYaw(
                setpoint.north_mps, setpoint.east_mps, setpoint.down_mps, setpoint.yaw_deg))
        except Exception as exc:
            raise VehicleError(f"velocity setpoint failed: {exc}") from exc

    async def set_position_ned(self, north_m: float, east_m: float, down_m: float, yaw_deg: float) -> None:
        # Queued only, as a velocity setpoint is: made on the loop.
        north_m, east_m = self._feed.frame.to_local(north_m, east_m)
        try:
            self._offboard_plugin().set_position_ned(PositionNedYaw(north_m, east_m, down_m, yaw_deg))
        except Exception as exc:
            raise VehicleError(f"position setpoint failed: {exc}") from exc

    def _offboard_plugin(self) -> Any:
        """The offboard plugin (a new one after `stop_setpoints`)."""
        if self._offboard is None:
            if self._system is None:
                raise VehicleError("not connected")
            self._offboard = OffboardAsync(self._system)
            self._plugins.append(self._offboard)
        return self._offboard._plugin

    def stop_setpoints(self) -> None:
        # The plugin has no way to stop re-sending but `stop`, which commands HOLD; destroyed, it stops
        # (OffboardImpl::deinit: stop_sending_setpoints) and commands nothing.
        offboard, self._offboard = self._offboard, None
        if offboard is not None:
            self._plugins.remove(offboard)
            offboard.destroy()

    # -- telemetry ------------------------------------------------------------------------------------
    def telemetry(self) -> AsyncIterator[Telemetry]:
        return self._feed.snapshots()

    def latest(self) -> Telemetry | None:
        return self._feed.latest()

    async def close(self) -> None:
        await stop_tasks(self._tasks)
        waiting = sum(1 for t in self._blocking_calls if t.is_alive())
        if self._mavsdk is not None and waiting:
            # Destroyed under a thread still inside it, the native library would crash: the process's
            # exit frees it instead.
            log.warning("MAVSDK is still inside %d call(s) to the autopilot: its link is left to the "
                        "process's exit", waiting)
            self._mavsdk = None
        if self._mavsdk is not None:
            # Plugins first, here: collected later in an executor thread, a plugin would destroy
            # itself beside mavsdk.destroy(), and the native library aborts the process.
            for plugin in self._plugins:
                plugin.destroy()
            self._plugins.clear()
            self._mavsdk.destroy()
            self._mavsdk = None


def _settle(future: asyncio.Future[Any], result: Any, error: BaseException | None) -> None:
    if not future.done():
        if error is not None:
            future.set_exception(error)
        else:
            future.set_result(result)
