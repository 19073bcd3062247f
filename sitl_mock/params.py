"""The few PX4 parameters that clients read or set, with PX4's names, types and meanings.

PX4 sends INT32 parameters "bytewise": the int's four bytes travel in PARAM_VALUE's float field.
PX4 stores any value a PARAM_SET brings (mavlink_parameters.cpp checks the name and the type, not
the metadata's range), so the mock does too; its physics uses the value clamped to the range.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    integer: bool
    minimum: float
    maximum: float
    meaning: str


class ParamError(ValueError):
    """A PARAM_SET that the mock refuses; the message names the parameter and the value."""


class Parameters:
    """Current values by name; names are PX4's (at most 16 characters)."""

    def __init__(self, specs: list[ParamSpec]) -> None:
        self.specs = {s.name: s for s in specs}
        self.order = [s.name for s in specs]
        self._values = {s.name: s.default for s in specs}

    def __getitem__(self, name: str) -> float:
        """The value the vehicle flies with: the stored one, clamped to the usable range."""
        spec = self.specs[name]
        return min(max(self._values[name], spec.minimum), spec.maximum)

    def stored(self, name: str) -> float:
        """The value as set (what PARAM_VALUE reports)."""
        return self._values[name]

    def __contains__(self, name: object) -> bool:
        return name in self._values

    def set(self, name: str, value: float) -> float:
        spec = self.specs.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter {name!r}")
        if not math.isfinite(value):
            raise ParamError(f"{name}: {value!r} is not a number")
        self._values[name] = float(round(value)) if spec.integer else float(value)
        return self._values[name]

    def index(self, name: str) -> int:
        return self.order.index(name)

    def wire_value(self, name: str) -> tuple[float, int]:
        """(param_value, param_type) as PX4 puts them in PARAM_VALUE."""
        value = self._values[name]
        if self.specs[name].integer:
            as_float: float = struct.unpack("<f", struct.pack("<i", int(value)))[0]
            return as_float, MAV_PARAM_TYPE_INT32
        return value, MAV_PARAM_TYPE_REAL32

    @staticmethod
    def from_wire(name_spec: ParamSpec, param_value: float, param_type: int) -> float:
        """Decode PARAM_SET's value (bytewise for INT32 as PX4 does)."""
        if name_spec.integer and param_type in (1, 2, 3, 4, 5, 6):
            as_int: int = struct.unpack("<i", struct.pack("<f", param_value))[0]
            return float(as_int)
        return float(param_value)


def px4_parameters(battery_capacity_mah: float, max_speed_mps: float) -> Parameters:
    """The parameters the mock honours, with PX4's defaults (v1.15) where PX4 has one that fits."""
    return Parameters(
        [
            ParamSpec("MIS_TAKEOFF_ALT", 2.5, False, 0.5, 500.0,
                      "takeoff altitude above home (m); lower NAV_TAKEOFF altitudes are raised to it"),
            ParamSpec("COM_OF_LOSS_T", 1.0, False, 0.1, 60.0,
                      "offboard setpoints older than this (world s) start the offboard failsafe"),
            ParamSpec("COM_OBL_RC_ACT", 0, True, 0, 7,
                      "offboard-loss action: 0 Position, 1 Altitude, 2 Stabilized (without RC: "
                      "NAV_RCL_ACT), 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm"),
            ParamSpec("NAV_RCL_ACT", 2, True, 0, 7,
                      "RC-loss action, also offboard loss's without RC: 1 Hold, 2 Return, 3 Land, "
                      "5 Terminate, 6 Disarm"),
            ParamSpec("COM_LOW_BAT_ACT", 0, True, 0, 3,
                      "battery failsafe: 0 warn, 2 land at critical, 3 return at critical, land at "
                      "emergency"),
            ParamSpec("BAT_LOW_THR", 0.15, False, 0.12, 0.4, "battery LOW warning at this fraction"),
            ParamSpec("BAT_CRIT_THR", 0.07, False, 0.05, 0.1, "battery CRITICAL warning at this fraction"),
            ParamSpec("BAT_EMERGEN_THR", 0.05, False, 0.03, 0.07,
                      "battery EMERGENCY warning at this fraction"),
            ParamSpec("COM_DISARM_LAND", 2.0, False, -1.0, 20.0,
                      "disarm this long (world s) after landing; negative: never"),
            ParamSpec("COM_SPOOLUP_TIME", 1.0, False, 0.0, 30.0,
                      "after arming the motors idle this long (world s) before the vehicle may climb"),
            ParamSpec("COM_DISARM_PRFLT", 10.0, False, -1.0, 60.0,
                      "disarm this long (world s) after arming without taking off; negative: never"),
            ParamSpec("RTL_RETURN_ALT", 60.0, False, 0.0, 500.0,
                      "RTL climbs to at least this altitude above home (m) before flying home"),
            ParamSpec("MPC_XY_CRUISE", 5.0, False, 1.0, max_speed_mps,
                      "horizontal speed of RTL and position setpoints (m/s)"),
            ParamSpec("MPC_XY_VEL_MAX", max_speed_mps, False, 1.0, 40.0,
                      "horizontal speed limit (m/s)"),
            ParamSpec("MPC_Z_VEL_MAX_UP", 3.0, False, 0.5, 8.0, "climb speed limit (m/s)"),
            ParamSpec("MPC_Z_VEL_MAX_DN", 1.5, False, 0.5, 4.0, "descent speed limit (m/s)"),
            ParamSpec("MPC_LAND_SPEED", 0.7, False, 0.2, 3.0, "descent speed near the ground (m/s)"),
            ParamSpec("MPC_TKO_SPEED", 1.5, False, 1.0, 5.0, "climb speed of TAKEOFF (m/s)"),
            ParamSpec("MPC_ACC_HOR", 5.0, False, 1.0, 15.0, "horizontal acceleration limit (m/s²)"),
            ParamSpec("BAT1_CAPACITY", battery_capacity_mah, False, -1.0, 100000.0,
                      "battery capacity (mAh), -1 unknown (PX4's default); when known, "
                      "fraction = 1 − current_consumed / BAT1_CAPACITY"),
            ParamSpec("BAT1_N_CELLS", 4, True, 1, 14, "cells in series"),
        ]
    )
