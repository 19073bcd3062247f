"""The autopilot as the companion sees it: one narrow interface (`Vehicle`), its MAVSDK
implementation and its signed pymavlink one, and the autopilot's clock.

`PymavlinkVehicle` is imported on first use only: pymavlink costs a flight over MAVSDK a tenth of a
second of startup for nothing.
"""

from typing import TYPE_CHECKING

from companion.vehicle.clock import AutopilotClock
from companion.vehicle.interface import FlightMode, Setpoint, Telemetry, Vehicle, VehicleError
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle

if TYPE_CHECKING:
    from companion.vehicle.pymavlink_vehicle import PymavlinkVehicle

__all__ = [
    "AutopilotClock", "FlightMode", "MavsdkVehicle", "PymavlinkVehicle", "Setpoint", "Telemetry", "Vehicle",
    "VehicleError",
]


def __getattr__(name: str) -> object:
    if name == "PymavlinkVehicle":
        from companion.vehicle.pymavlink_vehicle import PymavlinkVehicle

        return PymavlinkVehicle
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
