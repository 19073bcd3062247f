"""Offboard setpoints (SET_POSITION_TARGET_LOCAL_NED), checked the way PX4 would before use."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_NED = 8
ACCEPTED_FRAMES = (MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_NED)

IGNORE_X, IGNORE_Y, IGNORE_Z = 1, 2, 4
IGNORE_VX, IGNORE_VY, IGNORE_VZ = 8, 16, 32
IGNORE_ACCEL = 64 | 128 | 256
IGNORE_YAW, IGNORE_YAW_RATE = 1024, 2048
POSITION_BITS = IGNORE_X | IGNORE_Y | IGNORE_Z
VELOCITY_BITS = IGNORE_VX | IGNORE_VY | IGNORE_VZ

# Beyond these a setpoint is nonsense, not a request (PX4 drops such setpoints).
ABSURD_SPEED_MPS = 100.0
ABSURD_DISTANCE_M = 100_000.0


@dataclass(frozen=True)
class Setpoint:
    """A usable setpoint in local NED; `position` None means a pure velocity setpoint."""

    velocity: tuple[float, float, float] | None
    position: tuple[float, float, float] | None
    yaw: float | None


class SetpointError(ValueError):
    """Why a setpoint was not used (the mock logs it and keeps running)."""


def parse_local_ned(msg: Any, vehicle_yaw: float) -> Setpoint:
    """Validate a SET_POSITION_TARGET_LOCAL_NED; raise `SetpointError` naming what is wrong."""
    frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
    if frame not in ACCEPTED_FRAMES:
        raise SetpointError(f"coordinate_frame {frame} unsupported (LOCAL_NED 1 or BODY_NED 8)")
    use_position = mask & POSITION_BITS != POSITION_BITS
    use_velocity = mask & VELOCITY_BITS != VELOCITY_BITS
    if use_position and mask & POSITION_BITS:
        raise SetpointError(f"type_mask {mask}: position must use all of x, y, z or none")
    if use_velocity and mask & VELOCITY_BITS:
        raise SetpointError(f"type_mask {mask}: velocity must use all of vx, vy, vz or none")
    if not use_position and not use_velocity:
        raise SetpointError(f"type_mask {mask}: neither position nor velocity "
                            "(acceleration alone unsupported)")
    position = velocity = None
    if use_position:
        position = _finite_bounded("position", (msg.x, msg.y, msg.z), ABSURD_DISTANCE_M)
    if use_velocity:
        velocity = _finite_bounded("velocity", (msg.vx, msg.vy, msg.vz), ABSURD_SPEED_MPS)
    yaw: float | None = None
    if not mask & IGNORE_YAW:
        if not math.isfinite(msg.yaw):
            raise SetpointError(f"yaw {msg.yaw!r} is not finite")
        yaw = float(msg.yaw)
    if frame == MAV_FRAME_BODY_NED:
        # BODY_NED: axes turned with the vehicle's heading, origin at the local origin (PX4's reading).
        c, s = math.cos(vehicle_yaw), math.sin(vehicle_yaw)
        if velocity is not None:
            vx, vy, vz = velocity
            velocity = (c * vx - s * vy, s * vx + c * vy, vz)
        if yaw is not None:
            yaw += vehicle_yaw
    return Setpoint(velocity=velocity, position=position, yaw=yaw)


def _finite_bounded(what: str, values: tuple[float, float, float],
                    bound: float) -> tuple[float, float, float]:
    for axis, v in zip("xyz", values, strict=True):
        if not math.isfinite(v):
            raise SetpointError(f"{what} {axis} = {v!r} is not finite")
        if abs(v) > bound:
            raise SetpointError(f"{what} {axis} = {v:g} is absurd (|value| > {bound:g})")
    return float(values[0]), float(values[1]), float(values[2])
