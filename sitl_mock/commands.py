"""COMMAND_LONG / COMMAND_INT: what PX4 does with each command the mock knows, and the ACK result.

Every command gets an answer with PX4's result codes (commander/Commander.cpp handle_command): a
refused arm, disarm or mode change is TEMPORARILY_REJECTED; an ARM_DISARM param1 other than 0/1
is UNSUPPORTED; a DO_SET_MODE that names no mode PX4 knows is ACCEPTED and changes nothing;
commands the mock does not have are UNSUPPORTED. A NaN where a value is required is DENIED (PX4's
behaviour there is undefined). Refusals also go out as STATUSTEXT.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sitl_mock.flight import FORCE_MAGIC, CommandRefusedError
from sitl_mock.link import mavlink
from sitl_mock.px4_modes import AUTO, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, FlightMode
from sitl_mock.telemetry import Streams
from sitl_mock.vehicle import Vehicle

# Main modes PX4's DO_SET_MODE knows (MANUAL .. STABILIZED), and the AUTO sub-modes it switches to
# (0 means MISSION; READY 1 and the old 7 are "Unsupported auto mode"; 11-18 are external modes).
PX4_MAIN_MODES = range(1, 8)
PX4_AUTO_SUB_MODES = {0, 2, 3, 4, 5, 6, 8, 9, 10, *range(11, 19)}

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED

MAX_TAKEOFF_HEIGHT_M = 500.0


@dataclass(frozen=True)
class Outcome:
    result: int
    reason: str | None = None
    """Why a command was refused (None when accepted)."""
    then_send: int | None = None
    """A message id to send after the ACK (REQUEST_MESSAGE and friends)."""


def _denied(reason: str) -> Outcome:
    return Outcome(DENIED, reason)


def execute(command: int, p: list[float], v: Vehicle, streams: Streams) -> Outcome:
    """Carry out `command` with params p[0..6] (param1..param7)."""
    handler = _HANDLERS.get(command)
    if handler is None:
        return Outcome(UNSUPPORTED, f"command {command} unsupported")
    try:
        return handler(p, v, streams)
    except CommandRefusedError as refusal:
        return Outcome(refusal.result, refusal.reason)


def _arm_disarm(p: list[float], v: Vehicle, _: Streams) -> Outcome:
    if not math.isfinite(p[0]):
        return _denied(f"COMPONENT_ARM_DISARM: param1 must be 0 or 1, got {p[0]!r}")
    if round(p[0]) not in (0, 1):
        return Outcome(UNSUPPORTED, f"Unsupported ARM_DISARM param: {p[0]:.3f}")
    force = math.isfinite(p[1]) and round(p[1]) == FORCE_MAGIC
    now = v.clock.now()
    if round(p[0]) == 1:
        v.controller.arm(now, force)
    else:
        v.controller.disarm(now, force)
    return Outcome(ACCEPTED)


def _takeoff(p: list[float], v: Vehicle, _: Streams) -> Outcome:
    height = None
    if math.isfinite(p[6]):
        # param7 is the altitude AMSL; home is on the ground at the origin's altitude. Too low a
        # takeoff is raised to MIS_TAKEOFF_ALT (navigator/takeoff.cpp); too high is refused here.
        height = p[6] - (v.origin.alt_m - v.controller.home[2])
        if height > MAX_TAKEOFF_HEIGHT_M:
            return _denied(f"NAV_TAKEOFF: altitude {p[6]:g} m AMSL is {height:.1f} m above home (max 500)")
    v.controller.takeoff(v.clock.now(), height)
    return Outcome(ACCEPTED)


def _land(p: list[float], v: Vehicle, _: Streams) -> Outcome:
    v.controller.set_mode(FlightMode.LAND, v.clock.now())
    return Outcome(ACCEPTED)


def _return_to_launch(p: list[float], v: Vehicle, _: Streams) -> Outcome:
    v.controller.set_mode(FlightMode.RTL, v.clock.now())
    return Outcome(ACCEPTED)


def _set_mode(p: list[float], v: Vehicle, _: Streams) -> Outcome:
    if not all(math.isfinite(x) for x in p[:3]):
        return _denied(f"DO_SET_MODE: params 1-3 must be numbers, got {p[:3]!r}")
    main, sub = int(p[1]), int(p[2])
    if not int(p[0]) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or main not in PX4_MAIN_MODES:
        # PX4 finds no mode to change to and answers ACCEPTED without a change.
        return Outcome(ACCEPTED)
    if main == AUTO and sub not in PX4_AUTO_SUB_MODES:
        return Outcome(TEMPORARILY_REJECTED, "Unsupported auto mode")
    mode = FlightMode.from_main_sub(main, sub)
    if mode is None:
        return Outcome(TEMPORARILY_REJECTED, f"DO_SET_MODE: PX4 mode main {main} sub {sub} is not simulated")
    v.controller.set_mode(mode, v.clock.now())
    return Outcome(ACCEPTED)


def _request_message(p: list[float], v: Vehicle, _: Streams) -> Outcome:
    if not math.isfinite(p[0]):
        return _denied("REQUEST_MESSAGE: param1 (message id) must be a number")
    msg_id = int(p[0])
    if msg_id not in _REQUESTABLE:
        return _denied(f"REQUEST_MESSAGE: message {msg_id} not available")
    return Outcome(ACCEPTED, then_send=msg_id)


def _set_message_interval(p: list[float], v: Vehicle, streams: Streams) -> Outcome:
    if not (math.isfinite(p[0]) and math.isfinite(p[1])):
        return _denied("SET_MESSAGE_INTERVAL: params 1 and 2 must be numbers")
    msg_id = int(p[0])
    if not streams.knows(msg_id):
        return _denied(f"SET_MESSAGE_INTERVAL: message {msg_id} is not streamed by the mock")
    streams.set_interval(msg_id, p[1])
    return Outcome(ACCEPTED)


def _autopilot_capabilities(p: list[float], v: Vehicle, _: Streams) -> Outcome:
    return Outcome(ACCEPTED, then_send=mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)


def _home_position(p: list[float], v: Vehicle, _: Streams) -> Outcome:
    return Outcome(ACCEPTED, then_send=mavlink.MAVLINK_MSG_ID_HOME_POSITION)


_REQUESTABLE = {
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, mavlink.MAVLINK_MSG_ID_FLIGHT_INFORMATION,
    mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, mavlink.MAVLINK_MSG_ID_VFR_HUD,
}

_HANDLERS: dict[int, Callable[[list[float], Vehicle, Streams], Outcome]] = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    mavlink.MAV_CMD_NAV_TAKEOFF: _takeoff,
    mavlink.MAV_CMD_NAV_LAND: _land,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: _return_to_launch,
    mavlink.MAV_CMD_DO_SET_MODE: _set_mode,
    mavlink.MAV_CMD_REQUEST_MESSAGE: _request_message,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _autopilot_capabilities,
    mavlink.MAV_CMD_GET_HOME_POSITION: _home_position,
}

