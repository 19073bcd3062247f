"""The simulated vehicle as the MAVLink side sees it: its parts, and where it says it is.

The world (the flight, the truth log, the station, the IoT cells) runs in the scenario's frame.
What goes out over MAVLink is in the frame PX4 reports: EKF2 puts the local origin where it gets
its first position fix, i.e. where the vehicle boots (`local_origin`), and its global origin
(GPS_GLOBAL_ORIGIN) is the latitude/longitude of that point. The scenario's station is at the
geodetic anchor `Origin` (PX4 SITL's default home), so every scenario point has one lat/lon.
"""

from __future__ import annotations

from dataclasses import dataclass

from policies.world.scenario import Scenario
from sitl_mock.battery import Battery
from sitl_mock.clock import WorldClock
from sitl_mock.faults import FaultEffects
from sitl_mock.flight import FlightController
from sitl_mock.geodesy import Origin
from sitl_mock.params import Parameters


@dataclass
class Vehicle:
    scenario: Scenario
    clock: WorldClock
    controller: FlightController
    battery: Battery
    params: Parameters
    origin: Origin
    """Latitude/longitude of the scenario's station."""
    faults: FaultEffects
    local_origin: tuple[float, float] = (0.0, 0.0)
    """Where LOCAL_POSITION_NED's (0, 0) is, in scenario metres (the boot position, as EKF2 sets it)."""

    def to_local(self, north: float, east: float, down: float) -> tuple[float, float, float]:
        """A scenario-frame point in the frame the vehicle reports."""
        return north - self.local_origin[0], east - self.local_origin[1], down

    def from_local(self, north: float, east: float, down: float) -> tuple[float, float, float]:
        """A reported-frame point (an offboard position setpoint) in the scenario frame."""
        return north + self.local_origin[0], east + self.local_origin[1], down

    def to_global(self, north: float, east: float, down: float) -> tuple[float, float, float]:
        """(lat°, lon°, altitude AMSL m) of a scenario-frame point."""
        sn, se = self.scenario.flight.station_ned
        return self.origin.to_global(north - sn, east - se, down)

    def reported_position(self) -> tuple[float, float, float]:
        """Local NED position as the estimator reports it (a GPS glitch shifts it)."""
        m = self.controller.motion
        dn, de = self.faults.gps_glitch(self.clock.now())
        return self.to_local(m.north + dn, m.east + de, m.down)

    def reported_global(self) -> tuple[float, float, float]:
        m = self.controller.motion
        dn, de = self.faults.gps_glitch(self.clock.now())
        return self.to_global(m.north + dn, m.east + de, m.down)

    def battery_known(self) -> bool:
        return not self.faults.battery_unknown(self.clock.now())
