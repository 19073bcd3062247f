"""What the flight asks of the vehicle besides the stream of setpoints: take off, switch to OFFBOARD,
reach the route, land, hand back in HOLD.

Each command first tells `Authority` which modes it may lead to, so that any other mode is read as
someone else taking the vehicle (`companion.flight.safety`).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable

from companion.flight.record import Reporting
from companion.flight.return_to_charge import TAKEOFF_HANDOVER_M
from companion.flight.safety import Authority
from companion.flight.setpoint_stream import SetpointStream
from companion.flight.state_mapping import StateMapper
from companion.flight.steering import Course, Steering, ToPoint
from companion.vehicle.clock import AutopilotClock
from companion.vehicle.interface import FlightMode, Telemetry, Vehicle, VehicleError
from policies.world.scenario import Scenario

log = logging.getLogger(__name__)

TAKEOFF_TIMEOUT_S = 60.0
"""Autopilot seconds allowed to climb to the route's altitude."""
REACH_ROUTE_TIMEOUT_S = 120.0
"""Autopilot seconds allowed to fly from the takeoff point to the route."""
ARRIVED_M = 1.0
"""Within this distance (and this speed, in m/s) of a point, at altitude, the vehicle is there."""

BEFORE_OFFBOARD = {FlightMode.READY, FlightMode.HOLD, FlightMode.TAKEOFF, FlightMode.UNKNOWN}
LANDED = {FlightMode.LAND, FlightMode.HOLD, FlightMode.READY}


class Manoeuvres:
    def __init__(self, scenario: Scenario, vehicle: Vehicle, clock: AutopilotClock, authority: Authority,
                 steering: Steering, stream: SetpointStream, reporting: Reporting) -> None:
        self.scenario = scenario
        self.vehicle = vehicle
        self.clock = clock
        self.authority = authority
        self.steering = steering
        self.stream = stream
        self.reporting = reporting

    def latest(self) -> Telemetry:
        t = self.vehicle.latest()
        if t is None:
            raise VehicleError("no telemetry")
        return t

    async def wait_for(self, condition: Callable[[Telemetry], bool], *, timeout_s: float, what: str) -> None:
        """Wait (wall seconds) until the newest telemetry meets `condition`."""
        deadline = time.monotonic() + timeout_s
        while True:
            t = self.vehicle.latest()
            if t is not None and condition(t):
                return
            if time.monotonic() > deadline:
                raise VehicleError(f"timed out after {timeout_s:.1f} s waiting for {what}")
            await asyncio.sleep(0.01)

    async def get_on_route(self, take_over: bool, mapper: StateMapper) -> None:
        """From the ground (or, taking over, from where the vehicle flies) to the centre of a location:
        location 0 from the ground, the nearest one taking over."""
        await self.vehicle.wait_healthy()
        await self.wait_for(lambda t: math.isfinite(t.autopilot_time_s), timeout_s=10.0, what="telemetry")
        await self.wait_for(lambda _: self.clock.started, timeout_s=10.0, what="the autopilot's clock")
        t = self.latest()
        if take_over:
            if not t.in_air:
                raise VehicleError("--take-over: the vehicle is not flying")
            self.reporting.event("take_over", {"mode": t.flight_mode.value})
        else:
            if t.in_air:
                raise VehicleError("the vehicle is already flying; pass --take-over to take it over")
            await self.take_off()
        reading = mapper.read(self.latest(), time.monotonic())
        g = reading.state.global_location if take_over and reading.state else 0
        entry = self.steering.to_location_centre(g)
        await self.start_offboard(entry)
        await self.fly_to(entry)
        self.reporting.event("on_route", {"g": g})

    async def take_off(self) -> None:
        altitude = self.scenario.flight.altitude_m
        self.authority.expect(BEFORE_OFFBOARD | {self.latest().flight_mode})
        await self.vehicle.arm()
        await self.vehicle.takeoff(altitude)
        self.reporting.event("takeoff", {"altitude_m": altitude})
        handover = min(TAKEOFF_HANDOVER_M, altitude - 1.0)
        await self.wait_for(lambda t: t.in_air and -t.down_m >= handover,
                            timeout_s=self.clock.wall_seconds(TAKEOFF_TIMEOUT_S), what="the takeoff")

    async def start_offboard(self, course: Course) -> None:
        """Stream `course` and switch to OFFBOARD (PX4 takes it only once setpoints flow)."""
        before = (self.authority.expected or frozenset(BEFORE_OFFBOARD)) | {self.latest().flight_mode}
        self.authority.expect(before | {FlightMode.OFFBOARD}, settle_to={FlightMode.OFFBOARD})
        self.steering.steer(course)
        first = self.steering.setpoint(self.latest())
        assert first is not None  # a course always has a setpoint
        await self.vehicle.start_offboard(first)
        self.stream.start()
        await self.wait_for(lambda t: t.flight_mode is FlightMode.OFFBOARD, timeout_s=5.0, what="OFFBOARD")
        self.reporting.event("offboard", {})

    async def fly_to(self, target: ToPoint) -> None:
        """Fly to `target` at the route's altitude, and wait until the vehicle has stopped there."""
        self.steering.steer(target)
        altitude = self.scenario.flight.altitude_m

        def arrived(t: Telemetry) -> bool:
            return (math.hypot(t.north_m - target.north_m, t.east_m - target.east_m) <= ARRIVED_M
                    and abs(-t.down_m - altitude) <= ARRIVED_M
                    and math.hypot(t.velocity_north_mps, t.velocity_east_mps) <= ARRIVED_M)

        timeout = self.clock.wall_seconds(REACH_ROUTE_TIMEOUT_S)
        await self.wait_for(arrived, timeout_s=timeout, what="the route")

    async def land(self) -> None:
        """Stop streaming and hand the last metres to PX4's LAND."""
        self.steering.steer(None)
        self.authority.expect(LANDED | {FlightMode.OFFBOARD}, settle_to=LANDED)
        await self.vehicle.land()

    async def take_off_again(self, t: Telemetry) -> None:
        """After a battery swap: from LAND or READY back into the air."""
        self.authority.expect(BEFORE_OFFBOARD | {FlightMode.LAND}, settle_to=BEFORE_OFFBOARD)
        if t.flight_mode is FlightMode.LAND:
            # PX4 does not arm in LAND; HOLD first, as a pilot would.
            await self.vehicle.hold()
        if not t.armed:
            await self.vehicle.arm()
        await self.vehicle.takeoff(self.scenario.flight.altitude_m)

    async def hand_back(self, reason: str) -> None:
        """End in the autopilot's HOLD, unless a pilot has the vehicle (then: hands off)."""
        self.steering.steer(None)
        latest = self.vehicle.latest()
        if self.authority.released or latest is None or not latest.in_air:
            return
        self.authority.expect(set(FlightMode), settle_to={FlightMode.HOLD})
        try:
            await self.vehicle.hold()
            self.reporting.event("hold", {"reason": reason})
        except VehicleError as exc:
            log.error("could not hand the vehicle back in HOLD: %s", exc)

    async def watch_modes(self, on_takeover: Callable[[], None]) -> None:
        """Every snapshot: feed the clock, report mode changes, and judge who has the vehicle."""
        mode: FlightMode | None = None
        async for t in self.vehicle.telemetry():
            self.clock.observe(t.autopilot_time_s, t.received_wall_s)
            if t.flight_mode is not mode:
                if mode is not None:
                    self.reporting.event("mode", {"from": mode.value, "to": t.flight_mode.value})
                mode = t.flight_mode
            takeover = self.authority.observe(t.flight_mode)
            if takeover is not None:
                self.steering.steer(None)
                self.reporting.event("pilot_takeover", {"mode": t.flight_mode.value,
                                                        "message": takeover.describe()})
                on_takeover()
