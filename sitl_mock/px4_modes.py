"""PX4's flight modes as they appear over MAVLink: `custom_mode = main << 16 | sub << 24`."""

from __future__ import annotations

import enum

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

# Main modes.
MANUAL, ALTCTL, POSCTL, AUTO, ACRO, OFFBOARD, STABILIZED = 1, 2, 3, 4, 5, 6, 7
# AUTO sub-modes.
AUTO_READY, AUTO_TAKEOFF, AUTO_LOITER, AUTO_MISSION, AUTO_RTL, AUTO_LAND = 1, 2, 3, 4, 5, 6


class FlightMode(enum.Enum):
    """The modes the mock flies; value = (main, sub)."""

    POSCTL = (POSCTL, 0)
    OFFBOARD = (OFFBOARD, 0)
    TAKEOFF = (AUTO, AUTO_TAKEOFF)
    HOLD = (AUTO, AUTO_LOITER)
    RTL = (AUTO, AUTO_RTL)
    LAND = (AUTO, AUTO_LAND)
    TERMINATION = (MANUAL, 0)
    """Flight termination: motors off for good. PX4 reports it with the MANUAL main mode
    (mavlink/utilities get_px4_custom_mode); it is never entered by DO_SET_MODE."""

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return main << 16 | sub << 24

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> FlightMode | None:
        """The mode DO_SET_MODE asks for (main in param 2, sub in param 3), None if the mock lacks it."""
        for mode in cls:
            if mode is cls.TERMINATION:
                continue
            m, s = mode.value
            if m == main and (s == sub or (m != AUTO and sub == 0)):
                return mode
        return None

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> FlightMode | None:
        """The mode a heartbeat of the mock shows (MANUAL only ever means termination here)."""
        if custom_mode == cls.TERMINATION.custom_mode:
            return cls.TERMINATION
        return cls.from_main_sub((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    @property
    def label(self) -> str:
        return self.name

    @property
    def prevents_arming(self) -> bool:
        """PX4's mode_req_prevent_arming (ModeUtil/mode_requirements.cpp): RTL, LAND, termination."""
        return self in (FlightMode.RTL, FlightMode.LAND, FlightMode.TERMINATION)
