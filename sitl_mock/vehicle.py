"""The simulated vehicle as the MAVLink side sees it: its parts, and where it says it is."""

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
    faults: FaultEffects

    def reported_position(self) -> tuple[float, float, float]:
        """Local NED position as the estimator reports it (a GPS glitch shifts it)."""
        m = self.controller.motion
        dn, de = self.faults.gps_glitch(self.clock.now())
        return m.north + dn, m.east + de, m.down

    def battery_known(self) -> bool:
        return not self.faults.battery_unknown(self.clock.now())
