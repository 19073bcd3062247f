"""The autopilot as the companion sees it: one narrow interface (`Vehicle`), its MAVSDK
implementation and its signed pymavlink one, and the autopilot's clock."""

from companion.vehicle.clock import AutopilotClock
from companion.vehicle.interface import FlightMode, Setpoint, Telemetry, Vehicle, VehicleError
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle
from companion.vehicle.pymavlink_vehicle import PymavlinkVehicle

__all__ = [
    "AutopilotClock", "FlightMode", "MavsdkVehicle", "PymavlinkVehicle", "Setpoint", "Telemetry", "Vehicle",
    "VehicleError",
]
