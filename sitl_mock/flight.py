"""Flight modes that behave like PX4's, seen from outside: arming, takeoff, hold, offboard, RTL, land.

The controller turns the current mode into a velocity target for `kinematics.step`, keeps the
offboard setpoint timer and failsafe, detects landing and disarms the way PX4's commander does.
Times are world seconds. The PX4 source each rule follows is named where it is applied
(paths in PX4-Autopilot); docs/sitl_mock.md lists them.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sitl_mock.battery import Battery
from sitl_mock.kinematics import VERTICAL_ACCEL_MPS2, Limits, Motion, step
from sitl_mock.params import Parameters
from sitl_mock.px4_modes import FlightMode
from sitl_mock.setpoints import Setpoint

ARRIVED_M = 0.3
# Below this height LAND and RTL descend at MPC_LAND_SPEED (PX4's MPC_LAND_ALT2).
SLOW_DESCENT_HEIGHT_M = 5.0
POSITION_GAIN = 1.0  # 1/s: speed asked per metre of position error
FORCE_MAGIC = 21196  # param2 of COMPONENT_ARM_DISARM that skips the checks

# Failsafe actions, named as in commander/failsafe/framework.h.
POSITION, HOLD_ACTION, RETURN, LAND_ACTION, TERMINATE, DISARM = ("position", "hold", "return", "land",
                                                                "terminate", "disarm")
# COM_OBL_RC_ACT (failsafe.cpp fromOffboardLossActParam): 0 Position, 1 Altitude, 2 Stabilized
# are the manual-control fallbacks; the mock flies all three as POSCTL with centred sticks.
OFFBOARD_LOSS_ACTION = {0: POSITION, 1: POSITION, 2: POSITION, 3: RETURN, 4: LAND_ACTION, 5: HOLD_ACTION,
                        6: TERMINATE, 7: DISARM}
# NAV_RCL_ACT (failsafe.cpp fromNavDllOrRclActParam), the action that replaces a manual fallback when
# there is no RC (checkModeFallback): 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm (lockdown).
# 0 (disabled) and 7 (hold, no failsafe) select no action there; the mock holds for them.
RC_LOSS_ACTION = {0: HOLD_ACTION, 1: HOLD_ACTION, 2: RETURN, 3: LAND_ACTION, 5: TERMINATE, 6: DISARM,
                  7: HOLD_ACTION}
ACTION_MODE = {POSITION: FlightMode.POSCTL, HOLD_ACTION: FlightMode.HOLD, RETURN: FlightMode.RTL,
               LAND_ACTION: FlightMode.LAND, TERMINATE: FlightMode.TERMINATION}
# COM_LOW_BAT_ACT (failsafe.cpp fromBatteryWarningActParam): what the CRITICAL and EMERGENCY warnings
# do. 0 warns only (PX4's default), 2 lands, 3 returns at critical and lands at emergency.
LOW_BATTERY_ACTION = {2: (LAND_ACTION, LAND_ACTION), 3: (RETURN, LAND_ACTION)}


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class CommandRefusedError(Exception):
    """A command the vehicle will not carry out now; `result` is the MAV_RESULT to answer with."""

    def __init__(self, reason: str, result: int = 1) -> None:  # 1 = TEMPORARILY_REJECTED
        super().__init__(reason)
        self.reason = reason
        self.result = result


EventSink = Callable[[str, str, dict[str, Any]], None]


@dataclass(frozen=True)
class Target:
    """What the controller asks of the vehicle this step."""

    velocity: tuple[float, float, float]
    yaw: float | None


@dataclass(frozen=True)
class Px4Behaviour:
    """Switches for PX4 behaviours that a companion may not survive yet (see docs/sitl_mock.md)."""

    mode_after_disarm: bool = True
    """PX4's UserModeIntention::onDisarm: disarming returns to the last user-chosen mode that allows
    arming (never RTL, LAND or TAKEOFF). False: the mode stays what it was (LAND, RTL)."""
    rc: bool = True
    """An RC transmitter (a safety pilot) is connected; without one, COM_OBL_RC_ACT's manual
    fallbacks become NAV_RCL_ACT's action."""


class FlightController:
    def __init__(self, motion: Motion, battery: Battery, params: Parameters,
                 home: tuple[float, float, float], on_event: EventSink,
                 behaviour: Px4Behaviour = Px4Behaviour()) -> None:
        self.motion = motion
        self.battery = battery
        self.params = params
        self.home = home
        self.on_event = on_event
        self.behaviour = behaviour
        self.mode = FlightMode.HOLD
        # UserModeIntention's _nav_state_after_disarming (AUTO_LOITER at boot).
        self.mode_after_disarm = FlightMode.HOLD
        self.terminated = False
        self.offboard_intended = False
        """An offboard-loss failsafe has the vehicle and the user's intended mode is still OFFBOARD: fresh
        setpoints clear the failsafe and the vehicle is back in OFFBOARD (`step`). A mode command, a
        pilot's takeover, a battery failsafe or a disarm ends that intention."""
        self.offboard_refusals = 0  # the refuse_offboard fault
        self.stream_since = -math.inf  # when the current unbroken setpoint stream began
        self.battery_warning = 0  # index into BATTERY_WARNINGS: none, low, critical, emergency
        self.armed = False
        self.armed_at = -math.inf
        self.setpoint: Setpoint | None = None
        self.setpoint_time = -math.inf
        self.setpoints_received = 0
        self.hold_point = (motion.north, motion.east, motion.down)
        self.takeoff_height = params["MIS_TAKEOFF_ALT"]
        self.rtl_phase = "climb"
        self.rtl_height = 0.0
        self.battery_known = True
        self._flew_since_arming = False
        self._on_ground_since: float | None = None
        self._was_airborne = not motion.on_ground
        self.target = Target((0.0, 0.0, 0.0), None)

    # ------------------------------------------------------------------ commands
    def arm(self, now: float, force: bool = False) -> None:
        if self.armed:
            return
        if not force:
            reason = self.arming_refusal(now)
            if reason:
                raise CommandRefusedError(f"Arming denied: {reason}")
        self.armed = True
        self.armed_at = now
        self._flew_since_arming = not self.motion.on_ground
        self._on_ground_since = now if self.motion.on_ground else None
        self.hold_point = (self.motion.north, self.motion.east, self.motion.down)
        # Commander::arm sets home where the vehicle arms (COM_HOME_EN, on by default).
        if self.motion.on_ground:
            self.home = (self.motion.north, self.motion.east, 0.0)
        self.on_event("armed", "Armed by external command", {"force": force})
        if self.mode is FlightMode.TAKEOFF:  # takeoff was chosen while disarmed: it starts now
            self.hold_point = (self.motion.north, self.motion.east, -self.takeoff_height)

    def arming_refusal(self, now: float) -> str | None:
        """PX4-style pre-arm checks; None when the vehicle may arm."""
        if self.terminated:
            return "flight termination active (reboot needed)"
        if not self.battery_known:
            return "battery state unknown"
        if self.battery.fraction <= self.battery.scenario.flight.battery_reserve:
            return f"battery {self.battery.fraction:.0%} at or below the reserve"
        if self.mode.prevents_arming:
            return f"not armable in {self.mode.label}"
        if self.mode is FlightMode.OFFBOARD and not self.setpoint_fresh(now):
            return "offboard mode without a setpoint stream"
        return None

    def disarm(self, now: float, force: bool = False, reason: str = "external command") -> None:
        if not self.armed:
            return
        if not self.motion.on_ground and not force:
            raise CommandRefusedError("Disarming denied: not landed")  # Commander::disarm: DENIED
        self.armed = False
        self.offboard_intended = False  # UserModeIntention::onDisarm: the mode after disarming instead
        self.on_event("disarmed", f"Disarmed by {reason}", {"reason": reason})
        # UserModeIntention::onDisarm: back to the last user-chosen mode that allows arming.
        after = self.mode_after_disarm
        if self.behaviour.mode_after_disarm and not self.terminated and self.mode is not after:
            self._enter(after, now, "disarmed")

    def takeoff(self, now: float, height_m: float | None = None) -> None:
        """NAV_TAKEOFF: PX4 takes it also while disarmed (the climb starts at arming)."""
        self._refuse_if_terminated()
        self.offboard_intended = False  # the user now intends TAKEOFF
        minimum = self.params["MIS_TAKEOFF_ALT"]
        if height_m is None:
            height_m = minimum
        elif height_m < minimum - 0.1:
            # navigator/takeoff.cpp: a takeoff below home + MIS_TAKEOFF_ALT is raised to it.
            self.on_event("takeoff_raised", f"Using minimum takeoff altitude: {minimum:.2f} m",
                          {"asked_m": round(height_m, 2), "height_m": minimum})
            height_m = minimum
        self.takeoff_height = max(height_m, minimum)
        self._enter(FlightMode.TAKEOFF, now, "command")

    def set_mode(self, mode: FlightMode, now: float, source: str = "command") -> None:
        """A mode chosen by a user (command or pilot): UserModeIntention::change."""
        self._refuse_if_terminated()
        if mode is FlightMode.TAKEOFF:
            self.takeoff(now)
            return
        # Always allowed while disarmed; armed, the mode must be able to run (OFFBOARD needs a stream).
        if self.armed and mode is FlightMode.OFFBOARD and not self.setpoint_fresh(now):
            raise CommandRefusedError("Switching to OFFBOARD denied: no setpoint stream")
        if mode is FlightMode.OFFBOARD and self.offboard_refusals > 0:
            self.offboard_refusals -= 1
            raise CommandRefusedError("Switching to OFFBOARD denied (refuse_offboard fault)")
        if not mode.prevents_arming:
            self.mode_after_disarm = mode
        # UserModeIntention::change: the user's intended mode is now `mode` (even the one the vehicle is
        # already in, e.g. the failsafe's POSCTL): a failsafe that clears leaves the vehicle in it.
        self.offboard_intended = False
        if mode is self.mode:
            return
        self._enter(mode, now, source)

    def _refuse_if_terminated(self) -> None:
        if self.terminated:  # UserModeIntention::change never leaves termination
            raise CommandRefusedError("Mode change denied: flight termination active")

    def _enter(self, mode: FlightMode, now: float, source: str) -> None:
        previous = self.mode
        self.mode = mode
        if mode in (FlightMode.HOLD, FlightMode.POSCTL):
            self.hold_point = self._stopping_point()
        elif mode is FlightMode.RTL:
            # Entered on the ground, RTL has nothing to do: PX4 does not take off by itself.
            self.rtl_phase = "descend" if self.motion.on_ground else "climb"
            self.rtl_height = max(self.params["RTL_RETURN_ALT"], self.motion.height)
        elif mode is FlightMode.TAKEOFF:
            self.hold_point = (self.motion.north, self.motion.east, -self.takeoff_height)
        elif mode is FlightMode.TERMINATION:
            self.terminated = True
        if mode is not previous:  # a repeated command (e.g. a retried takeoff) only renews the target
            fields: dict[str, Any] = {"from": previous.label, "to": mode.label, "source": source}
            if mode is FlightMode.OFFBOARD:  # how long the stream had run when OFFBOARD began
                fields["stream_s"] = round(now - self.stream_since, 3) if self.setpoint_fresh(now) else None
            self.on_event("mode", f"Mode {previous.label} -> {mode.label} ({source})", fields)

    # ------------------------------------------------------------------ offboard setpoints
    def offer_setpoint(self, setpoint: Setpoint, now: float) -> None:
        if not self.setpoint_fresh(now):
            self.stream_since = now
        self.setpoint = setpoint
        self.setpoint_time = now
        self.setpoints_received += 1

    def setpoint_fresh(self, now: float) -> bool:
        return self.setpoint is not None and now - self.setpoint_time <= self.params["COM_OF_LOSS_T"]

    # ------------------------------------------------------------------ the control step
    def offboard_loss_action(self) -> str:
        """What PX4 does when OFFBOARD loses its setpoints (failsafe.cpp checkModeFallback)."""
        action = OFFBOARD_LOSS_ACTION.get(int(self.params.stored("COM_OBL_RC_ACT")), POSITION)
        if action == POSITION and not self.behaviour.rc:
            # A manual fallback without manual control: NAV_RCL_ACT's action instead.
            action = RC_LOSS_ACTION.get(int(self.params.stored("NAV_RCL_ACT")), HOLD_ACTION)
        return action

    def _failsafe(self, action: str, now: float, why: str) -> None:
        if action == DISARM:
            self.disarm(now, force=True, reason=f"failsafe ({why})")
        elif action == TERMINATE:
            self.armed = False
            self._enter(FlightMode.TERMINATION, now, "failsafe")
            self.on_event("terminated", f"Flight termination ({why})", {"why": why})
        elif ACTION_MODE[action] is not self.mode:
            self._enter(ACTION_MODE[action], now, "failsafe")

    def _battery_failsafe(self, now: float) -> None:
        """BAT_LOW_THR / BAT_CRIT_THR / BAT_EMERGEN_THR warnings and COM_LOW_BAT_ACT (failsafe.cpp)."""
        if not self.battery_known:
            return
        f = self.battery.fraction
        p = self.params
        warning = sum(f <= p[name] for name in ("BAT_LOW_THR", "BAT_CRIT_THR", "BAT_EMERGEN_THR"))
        if warning <= self.battery_warning:
            self.battery_warning = warning  # a swap lowers it; only a worse level is news
            return
        self.battery_warning = warning
        name = ("", "low", "critical", "emergency")[warning]
        self.on_event("battery_warning", f"Battery level {name}: {f:.0%} remaining", {"warning": name})
        actions = LOW_BATTERY_ACTION.get(int(self.params.stored("COM_LOW_BAT_ACT")))
        if actions is None or warning < 2 or not self.armed or self.motion.on_ground:
            return
        action = actions[warning - 2]
        # The battery's action stays while its warning does (failsafe.cpp checkStateAndMode): offboard
        # setpoints coming back no longer return the vehicle to OFFBOARD.
        self.offboard_intended = False
        if self.mode is FlightMode.LAND or (action == RETURN and self.mode is FlightMode.RTL):
            return
        self._failsafe(action, now, f"battery {name}")

    def step(self, now: float, dt: float) -> None:
        if self.offboard_intended and self.armed and self.setpoint_fresh(now):
            # The offboard signal is back (the same COM_OF_LOSS_T rule that lost it,
            # HealthAndArmingChecks/checks/offboardCheck.cpp): the mode fallback clears
            # (ClearCondition::WhenConditionClears, framework.cpp removeAction) and the vehicle flies the
            # user's intended mode again, OFFBOARD (Commander.cpp: nav_state = modeFromAction(None,
            # user intention)).
            self.offboard_intended = False
            self._enter(FlightMode.OFFBOARD, now, "failsafe cleared")
        # Disarmed, there is nothing to fail safe from.
        if self.mode is FlightMode.OFFBOARD and self.armed and not self.setpoint_fresh(now):
            action = self.offboard_loss_action()
            age = now - self.setpoint_time
            self.on_event("offboard_lost", f"Failsafe: offboard control lost (no setpoint for {age:.1f} s)",
                          {"age_s": round(age, 3), "action": action})
            self._failsafe(action, now, "offboard lost")
            # failsafe.cpp checkModeFallback: the action is the mode fallback of the user's intended mode,
            # which stays OFFBOARD (terminate never clears; a disarm changes the intention).
            self.offboard_intended = self.armed and not self.terminated
        self._battery_failsafe(now)
        self.target = self._mode_target() if self.armed else Target((0.0, 0.0, 0.0), None)
        if self.armed and self.motion.on_ground and now < self.armed_at + self.params["COM_SPOOLUP_TIME"]:
            # PX4's spool-up (mc_pos_control Takeoff: spoolup until COM_SPOOLUP_TIME after arming, then
            # ready_for_takeoff): the motors idle, the vehicle stays on the ground whatever it is asked.
            self.target = Target((0.0, 0.0, 0.0), self.target.yaw)
        limits = Limits(self.params["MPC_XY_VEL_MAX"], self.params["MPC_Z_VEL_MAX_UP"],
                        self.params["MPC_Z_VEL_MAX_DN"], self.params["MPC_ACC_HOR"],
                        self.battery.scenario.vehicle.vertical_acceleration_mps2)
        motors_on = self.armed
        # An armed vehicle on the ground that is not asked to climb stays put with idling motors.
        step(self.motion, dt, self.target.velocity, limits, self.target.yaw, motors_on)
        airborne = not self.motion.on_ground
        speed = math.sqrt(self.motion.vn ** 2 + self.motion.ve ** 2 + self.motion.vd ** 2)
        self.battery.step(dt, speed, airborne and self.armed)
        self._landing_logic(now, airborne)

    def _landing_logic(self, now: float, airborne: bool) -> None:
        if airborne and not self._was_airborne:
            self._flew_since_arming = True
            self._on_ground_since = None
            self.on_event("takeoff_detected", "Takeoff detected", {})
        elif not airborne and self._was_airborne:
            self._on_ground_since = now
            self.on_event("landed", "Landing detected", {"north": round(self.motion.north, 2),
                                                         "east": round(self.motion.east, 2),
                                                         "battery": round(self.battery.fraction, 4)})
        self._was_airborne = airborne
        reached = abs(self.motion.height - self.takeoff_height) < ARRIVED_M
        if self.mode is FlightMode.TAKEOFF and self.armed and reached:
            # Commander switches the user intention to AUTO_LOITER when the takeoff is done.
            self.mode_after_disarm = FlightMode.HOLD
            self._enter(FlightMode.HOLD, now, "takeoff complete")
        if not self.armed or airborne:
            return
        if self._on_ground_since is None:
            self._on_ground_since = now
        limit = self.params["COM_DISARM_LAND" if self._flew_since_arming else "COM_DISARM_PRFLT"]
        if limit >= 0 and now - self._on_ground_since >= limit and not self._asked_to_climb():
            why = "landed" if self._flew_since_arming else "no takeoff"
            self.disarm(now, reason=f"auto disarm ({why})")

    def _asked_to_climb(self) -> bool:
        return self.target.velocity[2] < -0.1

    def _mode_target(self) -> Target:
        m = self.motion
        if self.mode in (FlightMode.HOLD, FlightMode.POSCTL):
            if m.on_ground:
                return Target((0.0, 0.0, 0.0), None)
            return self._towards(self.hold_point, self.params["MPC_XY_CRUISE"])
        if self.mode is FlightMode.TAKEOFF:
            n, e, d = self.hold_point
            climb = self.params["MPC_TKO_SPEED"]
            vd = max(min((d - m.down) * POSITION_GAIN, climb), -climb)
            return Target((POSITION_GAIN * (n - m.north), POSITION_GAIN * (e - m.east), vd), None)
        if self.mode is FlightMode.OFFBOARD:
            return self._offboard_target()
        if self.mode is FlightMode.LAND:
            return self._land_here()
        if self.mode is FlightMode.TERMINATION:
            return Target((0.0, 0.0, 0.0), None)
        return self._rtl_target()

    def _land_here(self) -> Target:
        m = self.motion
        if m.on_ground:
            return Target((0.0, 0.0, 0.0), None)
        # Brake to a stop over the ground while descending.
        return Target((0.0, 0.0, self._descent_speed()), None)

    def _descent_speed(self) -> float:
        if self.motion.height > SLOW_DESCENT_HEIGHT_M:
            return self.params["MPC_Z_VEL_MAX_DN"]
        return self.params["MPC_LAND_SPEED"]

    def _rtl_target(self) -> Target:
        m = self.motion
        hn, he, _ = self.home
        if self.rtl_phase == "climb":
            if m.on_ground and not self.armed:
                return Target((0.0, 0.0, 0.0), None)
            if m.height >= self.rtl_height - ARRIVED_M:
                self.rtl_phase = "return"
            else:  # climb, braking in time to stop at the return altitude
                rise = self.rtl_height - m.height
                up = min(self.params["MPC_Z_VEL_MAX_UP"], math.sqrt(rise * VERTICAL_ACCEL_MPS2),
                         POSITION_GAIN * rise)
                return Target((0.0, 0.0, -up), None)
        if self.rtl_phase == "return":
            if math.hypot(hn - m.north, he - m.east) < ARRIVED_M and m.ground_speed < 0.5:
                self.rtl_phase = "descend"
                self.on_event("rtl_descend", "RTL: descending at home", {})
            else:
                return self._towards((hn, he, -self.rtl_height), self.params["MPC_XY_CRUISE"])
        if m.on_ground:
            return Target((0.0, 0.0, 0.0), None)
        t = self._towards((hn, he, m.down), self.params["MPC_XY_CRUISE"])
        return Target((t.velocity[0], t.velocity[1], self._descent_speed()), None)

    def _offboard_target(self) -> Target:
        sp = self.setpoint
        assert sp is not None  # OFFBOARD is never entered without a setpoint
        if sp.position is None:
            assert sp.velocity is not None
            return Target(sp.velocity, sp.yaw)
        vn, ve, vd = self._towards(sp.position, self.params["MPC_XY_VEL_MAX"]).velocity
        if sp.velocity is not None:  # feed-forward
            vn, ve, vd = vn + sp.velocity[0], ve + sp.velocity[1], vd + sp.velocity[2]
        return Target((vn, ve, vd), sp.yaw)

    def _towards(self, point: tuple[float, float, float], cruise: float) -> Target:
        """Velocity that reaches `point` without overshoot: P control, capped by the braking distance."""
        m = self.motion
        dn, de, dd = point[0] - m.north, point[1] - m.east, point[2] - m.down
        dist = math.hypot(dn, de)
        speed = min(cruise, POSITION_GAIN * dist, math.sqrt(2.0 * 0.5 * self.params["MPC_ACC_HOR"] * dist))
        vn, ve = (dn / dist * speed, de / dist * speed) if dist > 1e-6 else (0.0, 0.0)
        vd = max(min(dd * POSITION_GAIN, self.params["MPC_Z_VEL_MAX_DN"]), -self.params["MPC_Z_VEL_MAX_UP"])
        return Target((vn, ve, vd), None)

    def _stopping_point(self) -> tuple[float, float, float]:
        m = self.motion
        a = self.params["MPC_ACC_HOR"]
        speed = m.ground_speed
        reach = speed / (2.0 * a)  # distance per unit velocity to brake at a
        down = m.down if not m.on_ground else 0.0
        return (m.north + m.vn * reach, m.east + m.ve * reach, down)

    # ------------------------------------------------------------------ reports
    @property
    def landed_state(self) -> LandedState:
        if self.motion.on_ground:
            return LandedState.ON_GROUND
        if self.mode is FlightMode.TAKEOFF:
            return LandedState.TAKEOFF
        if self.mode is FlightMode.LAND or (self.mode is FlightMode.RTL and self.rtl_phase == "descend"):
            return LandedState.LANDING
        return LandedState.IN_AIR

    @property
    def commanded_speed(self) -> float:
        """Horizontal speed asked for: the offboard setpoint's in OFFBOARD, the mode's own otherwise."""
        sp = self.setpoint
        if self.mode is FlightMode.OFFBOARD and sp is not None and sp.velocity is not None:
            return math.hypot(sp.velocity[0], sp.velocity[1])
        return math.hypot(self.target.velocity[0], self.target.velocity[1])
