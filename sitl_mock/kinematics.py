"""The vehicle's motion: first-order velocity tracking with acceleration and speed limits.

A multirotor under PX4's position controller follows a velocity target closely; the mock models
that as dv/dt = (v_target − v)/τ, with the acceleration clipped to the horizontal and vertical
limits and the target clipped to the speed limits. The ground is at down = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GRAVITY = 9.81
VELOCITY_TIME_CONSTANT_S = 0.3
VERTICAL_ACCEL_MPS2 = 3.0
SUBSTEP_S = 0.02
MAX_SUBSTEPS = 20
# Stationary on the ground: below this height (m) and vertical speed (m/s).
GROUND_HEIGHT_M = 0.05


@dataclass(frozen=True)
class Limits:
    horizontal_mps: float
    up_mps: float
    down_mps: float
    accel_horizontal_mps2: float
    accel_vertical_mps2: float = VERTICAL_ACCEL_MPS2


@dataclass
class Motion:
    """Where the vehicle is and how it moves, local NED (m, m/s), yaw in radians from north."""

    north: float
    east: float
    down: float
    vn: float = 0.0
    ve: float = 0.0
    vd: float = 0.0
    yaw: float = 0.0
    an: float = 0.0
    ae: float = 0.0

    @property
    def height(self) -> float:
        return -self.down

    @property
    def ground_speed(self) -> float:
        return math.hypot(self.vn, self.ve)

    @property
    def on_ground(self) -> bool:
        return self.height <= GROUND_HEIGHT_M

    def roll_pitch(self) -> tuple[float, float]:
        """Tilt that would produce the current horizontal acceleration (for ATTITUDE)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        forward = c * self.an + s * self.ae
        right = -s * self.an + c * self.ae
        return math.atan2(right, GRAVITY), -math.atan2(forward, GRAVITY)


def clip_target(vn: float, ve: float, vd: float, limits: Limits) -> tuple[float, float, float]:
    speed = math.hypot(vn, ve)
    if speed > limits.horizontal_mps:
        k = limits.horizontal_mps / speed
        vn, ve = vn * k, ve * k
    vd = min(max(vd, -limits.up_mps), limits.down_mps)
    return vn, ve, vd


def step(motion: Motion, dt: float, target: tuple[float, float, float], limits: Limits,
         yaw_target: float | None, motors_on: bool) -> None:
    """Advance `motion` by `dt` world seconds towards the velocity `target` (NED)."""
    if not motors_on:
        motion.vn = motion.ve = motion.an = motion.ae = 0.0
        # A vehicle with motors off falls (or stays on the ground).
        motion.vd = 0.0 if motion.on_ground else min(motion.vd + GRAVITY * dt, 20.0)
        motion.down = min(motion.down + motion.vd * dt, 0.0)
        return
    tn, te, td = clip_target(*target, limits)
    if motion.on_ground and motion.down >= 0.0 and td >= 0.0:
        # Landed and not asked to climb: a multirotor on its skids does not slide.
        motion.vn = motion.ve = motion.vd = motion.an = motion.ae = 0.0
        return
    remaining = dt
    # At high speedups a step is long: at most MAX_SUBSTEPS substeps (the no-overshoot clamps
    # below keep the integration stable at any substep).
    substep = max(SUBSTEP_S, dt / MAX_SUBSTEPS)
    while remaining > 1e-9:
        h = min(substep, remaining)
        remaining -= h
        an = (tn - motion.vn) / VELOCITY_TIME_CONSTANT_S
        ae = (te - motion.ve) / VELOCITY_TIME_CONSTANT_S
        a = math.hypot(an, ae)
        if a > limits.accel_horizontal_mps2:
            k = limits.accel_horizontal_mps2 / a
            an, ae = an * k, ae * k
        # Never overshoot the target within one substep.
        if abs(an * h) > abs(tn - motion.vn):
            an = (tn - motion.vn) / h
        if abs(ae * h) > abs(te - motion.ve):
            ae = (te - motion.ve) / h
        ad = (td - motion.vd) / VELOCITY_TIME_CONSTANT_S
        ad = min(max(ad, -limits.accel_vertical_mps2), limits.accel_vertical_mps2)
        if abs(ad * h) > abs(td - motion.vd):
            ad = (td - motion.vd) / h
        motion.vn += an * h
        motion.ve += ae * h
        motion.vd += ad * h
        motion.an, motion.ae = an, ae
        motion.north += motion.vn * h
        motion.east += motion.ve * h
        motion.down += motion.vd * h
        if motion.down >= 0.0:
            # On the ground: no sinking and no sliding.
            motion.down = 0.0
            motion.vd = min(motion.vd, 0.0)
            motion.vn = motion.ve = 0.0
    if yaw_target is not None and math.isfinite(yaw_target):
        motion.yaw = yaw_target
    elif motion.ground_speed > 1.0:
        motion.yaw = math.atan2(motion.ve, motion.vn)
