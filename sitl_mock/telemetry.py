"""The messages a PX4 streams unasked, built from the vehicle's state, and their rates.

Rates are in world Hz, as a PX4 running on simulated time would send them, capped at
`MAX_WALL_HZ` on the wall clock; the heartbeat always goes out at least once per wall second
(MAVSDK's link timeout is wall-clock).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sitl_mock.link import mavlink
from sitl_mock.px4_modes import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED
from sitl_mock.vehicle import Vehicle

MAX_WALL_HZ = 50.0
UINT16_MAX = 65535
INT16_MAX = 32767

# MAV_SYS_STATUS_SENSOR bits the mock has, all simulated and present.
SENSOR_GYRO = 1
SENSOR_ACCEL = 2
SENSOR_MAG = 4
SENSOR_BARO = 8
SENSOR_GPS = 32
SENSOR_RATE_CONTROL = 1024
SENSOR_ATTITUDE = 2048
SENSOR_YAW = 4096
SENSOR_Z_CONTROL = 8192
SENSOR_XY_CONTROL = 16384
SENSOR_MOTORS = 32768
SENSOR_AHRS = 1 << 21
SENSOR_BATTERY = 1 << 25
SENSOR_PREARM_CHECK = 1 << 28
PRESENT = (SENSOR_GYRO | SENSOR_ACCEL | SENSOR_MAG | SENSOR_BARO | SENSOR_GPS | SENSOR_RATE_CONTROL
           | SENSOR_ATTITUDE | SENSOR_YAW | SENSOR_Z_CONTROL | SENSOR_XY_CONTROL | SENSOR_MOTORS
           | SENSOR_AHRS | SENSOR_BATTERY | SENSOR_PREARM_CHECK)


@dataclass(frozen=True)
class StreamRate:
    msg_id: int
    name: str
    world_hz: float


DEFAULT_RATES = [
    StreamRate(mavlink.MAVLINK_MSG_ID_HEARTBEAT, "HEARTBEAT", 1.0),
    StreamRate(mavlink.MAVLINK_MSG_ID_SYS_STATUS, "SYS_STATUS", 2.0),
    StreamRate(mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, "SYSTEM_TIME", 1.0),
    StreamRate(mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, "GPS_RAW_INT", 2.0),
    StreamRate(mavlink.MAVLINK_MSG_ID_ATTITUDE, "ATTITUDE", 10.0),
    StreamRate(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "LOCAL_POSITION_NED", 20.0),
    StreamRate(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, "GLOBAL_POSITION_INT", 20.0),
    StreamRate(mavlink.MAVLINK_MSG_ID_VFR_HUD, "VFR_HUD", 4.0),
    StreamRate(mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, "BATTERY_STATUS", 1.0),
    StreamRate(mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, "EXTENDED_SYS_STATE", 2.0),
    StreamRate(mavlink.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION", 0.5),
    StreamRate(mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, "GPS_GLOBAL_ORIGIN", 0.2),
]


class Streams:
    """When each stream is next due (wall seconds); SET_MESSAGE_INTERVAL changes a rate."""

    def __init__(self, speedup: float) -> None:
        self.speedup = speedup
        self.rates = {r.msg_id: r.world_hz for r in DEFAULT_RATES}
        self.defaults = dict(self.rates)
        self._next = dict.fromkeys(self.rates, 0.0)

    def knows(self, msg_id: int) -> bool:
        return msg_id in self.defaults

    def set_interval(self, msg_id: int, interval_us: float) -> None:
        """MAVLink semantics: -1 disables, 0 restores the default, > 0 sets the interval (world µs)."""
        if interval_us < 0:
            self.rates[msg_id] = 0.0
        elif interval_us == 0:
            self.rates[msg_id] = self.defaults[msg_id]
        else:
            self.rates[msg_id] = 1e6 / interval_us
        self._next[msg_id] = 0.0

    def wall_period(self, msg_id: int) -> float:
        hz = self.rates[msg_id]
        period = 1.0 / (hz * self.speedup) if hz > 0 else math.inf
        period = max(period, 1.0 / MAX_WALL_HZ)
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            period = min(period, 1.0)
        return period

    def due(self, wall: float) -> list[int]:
        ready = []
        for msg_id, t in self._next.items():
            if wall >= t:
                period = self.wall_period(msg_id)
                if math.isinf(period):
                    continue
                ready.append(msg_id)
                # Keep the cadence, but never try to catch up a backlog.
                self._next[msg_id] = max(t + period, wall + 0.5 * period)
        return ready


def build(msg_id: int, v: Vehicle, mav: Any) -> Any | None:
    """The message `msg_id` as the vehicle would send it now, None if the mock does not have it."""
    builder = _BUILDERS.get(msg_id)
    return builder(v, mav) if builder else None


def heartbeat(v: Vehicle, mav: Any) -> Any:
    c = v.controller
    base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if c.armed else 0)
    status = mavlink.MAV_STATE_ACTIVE if c.armed else mavlink.MAV_STATE_STANDBY
    if c.terminated:
        status = mavlink.MAV_STATE_FLIGHT_TERMINATION
    return mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base,
                                c.mode.custom_mode, status)


def _battery_fields(v: Vehicle) -> tuple[int, int, int]:
    """(voltage mV, current cA, remaining %) or the 'unknown' values."""
    b = v.battery
    if not v.battery_known():
        return UINT16_MAX, -1, -1
    # The scenario's batteries last minutes, so currents can exceed int16 centiamperes: clip.
    return int(b.voltage_v * 1000), min(int(b.current_a * 100), INT16_MAX), round(100 * _reported_fraction(v))


def _reported_fraction(v: Vehicle) -> float:
    """The charge the battery monitor reports: the truth, unless a battery_misreport fault says otherwise."""
    lie = v.faults.misreported_battery(v.clock.now())
    return v.battery.fraction if lie is None else lie


def sys_status(v: Vehicle, mav: Any) -> Any:
    health = PRESENT
    if not v.battery_known():
        health &= ~SENSOR_BATTERY
    if v.controller.arming_refusal(v.clock.now()) is not None and not v.controller.armed:
        health &= ~SENSOR_PREARM_CHECK
    mv, ca, pct = _battery_fields(v)
    return mav.sys_status_encode(PRESENT, PRESENT, health, 150, mv, ca, pct, 0, 0, 0, 0, 0, 0)


def battery_status(v: Vehicle, mav: Any) -> Any:
    b = v.battery
    mv, ca, pct = _battery_fields(v)
    voltages = [mv] + [UINT16_MAX] * 9
    consumed = round((1.0 - _reported_fraction(v)) * b.capacity_mah) if v.battery_known() else -1
    # PX4's warning levels (lib/battery: BAT_LOW_THR, BAT_CRIT_THR, BAT_EMERGEN_THR) as charge_state.
    p, fraction = v.params, _reported_fraction(v)
    if not v.battery_known():
        state = mavlink.MAV_BATTERY_CHARGE_STATE_UNDEFINED
    elif fraction <= p["BAT_EMERGEN_THR"]:
        state = mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY
    elif fraction <= p["BAT_CRIT_THR"]:
        state = mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
    elif fraction <= p["BAT_LOW_THR"]:
        state = mavlink.MAV_BATTERY_CHARGE_STATE_LOW
    else:
        state = mavlink.MAV_BATTERY_CHARGE_STATE_OK
    return mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO,
                                     INT16_MAX, voltages, ca, consumed, -1, pct, 0, state)


def extended_sys_state(v: Vehicle, mav: Any) -> Any:
    return mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, int(v.controller.landed_state))


def local_position_ned(v: Vehicle, mav: Any) -> Any:
    m = v.controller.motion
    n, e, d = v.reported_position()
    return mav.local_position_ned_encode(v.clock.boot_ms(), n, e, d, m.vn, m.ve, m.vd)


def global_position_int(v: Vehicle, mav: Any) -> Any:
    m = v.controller.motion
    _, _, d = v.reported_position()
    lat, lon, alt = v.reported_global()
    hdg = int(math.degrees(m.yaw) % 360.0 * 100)
    return mav.global_position_int_encode(v.clock.boot_ms(), int(lat * 1e7), int(lon * 1e7),
                                          int(alt * 1000), int(-d * 1000), int(m.vn * 100),
                                          int(m.ve * 100), int(m.vd * 100), hdg)


def gps_raw_int(v: Vehicle, mav: Any) -> Any:
    m = v.controller.motion
    lat, lon, alt = v.reported_global()
    cog = int(math.degrees(math.atan2(m.ve, m.vn)) % 360.0 * 100) if m.ground_speed > 0.1 else UINT16_MAX
    # time_usec since boot, as PX4 stamps it (world time).
    return mav.gps_raw_int_encode(v.clock.boot_ms() * 1000, mavlink.GPS_FIX_TYPE_3D_FIX, int(lat * 1e7),
                                  int(lon * 1e7), int(alt * 1000), 80, 120, int(m.ground_speed * 100),
                                  cog, 14)


def attitude(v: Vehicle, mav: Any) -> Any:
    m = v.controller.motion
    roll, pitch = m.roll_pitch()
    yaw = (m.yaw + math.pi) % (2 * math.pi) - math.pi
    return mav.attitude_encode(v.clock.boot_ms(), roll, pitch, yaw, 0.0, 0.0, 0.0)


def vfr_hud(v: Vehicle, mav: Any) -> Any:
    m = v.controller.motion
    _, _, alt = v.reported_global()
    throttle = 50 if v.controller.armed and not m.on_ground else 0
    return mav.vfr_hud_encode(m.ground_speed, m.ground_speed, int(math.degrees(m.yaw) % 360), throttle,
                              alt, -m.vd)


def system_time(v: Vehicle, mav: Any) -> Any:
    return mav.system_time_encode(v.clock.unix_usec(), v.clock.boot_ms())


def home_position(v: Vehicle, mav: Any) -> Any:
    home = v.controller.home
    lat, lon, alt = v.to_global(*home)
    n, e, d = v.to_local(*home)
    return mav.home_position_encode(int(lat * 1e7), int(lon * 1e7), int(alt * 1000), n, e, d,
                                    [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, v.clock.boot_ms() * 1000)


def gps_global_origin(v: Vehicle, mav: Any) -> Any:
    """EKF2's origin: the latitude/longitude/altitude of LOCAL_POSITION_NED's (0, 0, 0)."""
    lat, lon, alt = v.to_global(*v.local_origin, 0.0)
    return mav.gps_global_origin_encode(int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                        v.clock.boot_ms() * 1000)


def flight_information(v: Vehicle, mav: Any) -> Any:
    """FLIGHT_INFORMATION (MAVSDK's info plugin asks for it); arming and takeoff times unknown (0)."""
    return mav.flight_information_encode(v.clock.boot_ms(), 0, 0, 1)


def autopilot_version(v: Vehicle, mav: Any) -> Any:
    # What the mock really honours, named as PX4 names them (mavlink_main.cpp get_capabilities);
    # PX4 also claims MISSION_FLOAT, FTP, SET_ATTITUDE_TARGET and SET_ACTUATOR_TARGET.
    caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
    # Version 1.15.0, release (type 255), in PX4's packing.
    sw = (1 << 24) | (15 << 16) | (0 << 8) | 255
    return mav.autopilot_version_encode(caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x4D4F434B,
                                        [0] * 18)


_BUILDERS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin,
    mavlink.MAVLINK_MSG_ID_FLIGHT_INFORMATION: flight_information,
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}
