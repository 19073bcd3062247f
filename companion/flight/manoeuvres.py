"""What the flight asks of the vehicle besides the stream of setpoints: take off, switch to OFFBOARD,
reach the route, land, hand back in HOLD.

Each command first tells `Authority` which modes it may lead to, so that any other mode is read as
someone else taking the vehicle (`companion.flight.safety`), or, right after a gap in the telemetry, as
the autopilot's answer to a lost link.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable

from companion.flight.record import Reporting
from companion.flight.safety import STALE_SLOTS_TO_GIVE_UP, Authority, LinkGaps
from companion.flight.setpoint_stream import SetpointStream
from companion.flight.state_mapping import StateMapper
from companion.flight.steering import Course, Hover, Steering, ToPoint
from companion.vehicle.anchor import PX4_SITL_HOME, AnchorError, anchor, check_at_home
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
ARM_TIMEOUT_S = 5.0
"""Wall seconds for the heartbeat to show the vehicle armed once the arm command is accepted."""
STREAM_BEFORE_OFFBOARD_S = 1.0
"""Autopilot seconds of setpoints before asking for OFFBOARD: PX4 takes OFFBOARD only once it counts
the stream as alive (commander's offboard check), and a request too early is refused."""
OFFBOARD_TRIES = 3
"""Requests for OFFBOARD before giving up; between two, another half second of setpoints."""

BEFORE_OFFBOARD = {FlightMode.READY, FlightMode.HOLD, FlightMode.TAKEOFF, FlightMode.UNKNOWN}
ARMABLE = {FlightMode.READY, FlightMode.HOLD, FlightMode.TAKEOFF}
"""Modes to arm from; from any other (LAND, RTL, or OFFBOARD where PX4 put the vehicle after its last
disarm, UserModeIntention::onDisarm) the companion switches to HOLD first, as a pilot would."""
LANDED = {FlightMode.LAND, FlightMode.HOLD, FlightMode.READY}


class TelemetryLostError(RuntimeError):
    """No telemetry for `STALE_SLOTS_TO_GIVE_UP` slots while the companion flew the vehicle: the flight
    ends (`telemetry_lost`), and the autopilot's offboard-loss failsafe has, or will have, the vehicle."""


class Manoeuvres:
    def __init__(self, scenario: Scenario, vehicle: Vehicle, clock: AutopilotClock, authority: Authority,
                 steering: Steering, stream: SetpointStream, reporting: Reporting,
                 station_lat_lon: tuple[float, float] = PX4_SITL_HOME) -> None:
        self.scenario = scenario
        self.station_lat_lon = station_lat_lon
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

    def check_link(self, t: Telemetry) -> None:
        """Raise `TelemetryLostError` if the companion is flying the vehicle (streaming a course) and has
        heard nothing from it for `STALE_SLOTS_TO_GIVE_UP` slots (the slot loop's rule, for the flights
        to and from the station; meanwhile the steering hovers, `Steering.setpoint`)."""
        if self.steering.course is None:
            return  # landing, docked, handed back: nothing is being flown on the telemetry
        silent_s = time.monotonic() - t.received_wall_s
        limit_s = self.clock.wall_seconds(STALE_SLOTS_TO_GIVE_UP * self.scenario.uav.slot_s)
        if silent_s > limit_s:
            raise TelemetryLostError(
                f"no telemetry for {silent_s:.1f} s of wall time ({STALE_SLOTS_TO_GIVE_UP} slots) while "
                "flying: the link is lost, the autopilot's failsafe has the vehicle")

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
        await self.anchor_at_home()
        t = self.latest()
        if take_over:
            if not t.in_air:
                raise VehicleError("--take-over: the vehicle is not flying")
            self.reporting.event("take_over", {"mode": t.flight_mode.value})
            self.authority.flying = t.armed
        else:
            if t.in_air:
                raise VehicleError("the vehicle is already flying; pass --take-over to take it over")
            try:
                check_at_home(self.scenario.flight.station_ned, t.north_m, t.east_m)
            except AnchorError as exc:
                raise VehicleError(f"refusing to fly: {exc}") from None
            await self.take_off()
        reading = mapper.read(self.latest(), time.monotonic())
        g = reading.state.global_location if take_over and reading.state else 0
        entry = self.steering.to_location_centre(g)
        await self.start_offboard(entry)
        await self.fly_to(entry)
        self.reporting.event("on_route", {"g": g})

    async def anchor_at_home(self) -> None:
        """Put the scenario's station at the autopilot's home, or refuse (`companion.vehicle.anchor`)."""
        home = await self.vehicle.home()
        try:
            frame = anchor(home, self.scenario.flight.station_ned, self.station_lat_lon)
        except AnchorError as exc:
            raise VehicleError(f"refusing to fly: {exc}") from None
        self.vehicle.set_frame(frame)  # from now on every position reads in the scenario's frame
        self.reporting.event("anchored", {"home_lat_deg": home.latitude_deg,
                                          "home_lon_deg": home.longitude_deg,
                                          "offset_north_m": round(frame.offset_north_m, 3),
                                          "offset_east_m": round(frame.offset_east_m, 3)})

    async def arm_from_the_ground(self, t: Telemetry) -> None:
        """Arm from a mode PX4 arms in (HOLD first, if PX4 left the vehicle elsewhere), and wait until the
        heartbeat shows it armed: from then on a disarm is someone else's."""
        if not t.armed:
            if t.flight_mode not in ARMABLE:
                await self.vehicle.hold()
            await self.vehicle.arm()
            await self.wait_for(lambda tt: tt.armed, timeout_s=ARM_TIMEOUT_S, what="the vehicle to arm")
        self.authority.flying = True

    async def take_off(self) -> None:
        altitude = self.scenario.flight.altitude_m
        t = self.latest()
        self.authority.expect(BEFORE_OFFBOARD | {t.flight_mode})
        await self.arm_from_the_ground(t)
        await self.vehicle.takeoff(altitude)
        self.reporting.event("takeoff", {"altitude_m": altitude})
        handover = min(self.scenario.vehicle.handover_m, altitude - 1.0)
        await self.wait_for(lambda t: t.in_air and -t.down_m >= handover,
                            timeout_s=self.clock.wall_seconds(TAKEOFF_TIMEOUT_S), what="the takeoff")

    async def start_offboard(self, course: Course) -> None:
        """Stream `course` for a second, then switch to OFFBOARD; a refused switch is asked again, a
        bounded number of times, with more setpoints between."""
        before = (self.authority.expected or frozenset(BEFORE_OFFBOARD)) | {self.latest().flight_mode}
        self.authority.expect(before | {FlightMode.OFFBOARD}, settle_to={FlightMode.OFFBOARD})
        self.steering.steer(course)
        self.stream.start()
        # A stream already running (during PX4's TAKEOFF after a swap, which ignores it) counts.
        streamed = self.stream.streaming_for_s()
        await self.clock.sleep_until(self.clock.now() + max(STREAM_BEFORE_OFFBOARD_S - streamed, 0.0))
        for attempt in range(1, OFFBOARD_TRIES + 1):
            first = self.steering.setpoint(self.latest())
            if first is None:  # someone else took the vehicle meanwhile: the watcher ends the flight
                raise VehicleError("offboard start: no course to fly (the vehicle was taken)")
            try:
                await self.vehicle.start_offboard(first)
                break
            except VehicleError as exc:
                if attempt == OFFBOARD_TRIES:
                    raise VehicleError(f"{exc} ({OFFBOARD_TRIES} requests refused)") from exc
                log.warning("%s; asking again (%d of %d)", exc, attempt + 1, OFFBOARD_TRIES)
                self.reporting.event("offboard_refused", {"attempt": attempt, "error": str(exc)})
                await self.clock.sleep_until(self.clock.now() + STREAM_BEFORE_OFFBOARD_S / 2)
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
        """Stop streaming and hand the last metres to PX4's LAND (it disarms by itself once down)."""
        self.steering.steer(None)
        self.authority.flying = False
        self.authority.expect(LANDED | {FlightMode.OFFBOARD}, settle_to=LANDED)
        await self.vehicle.land()

    async def take_off_again(self, t: Telemetry) -> None:
        """After a battery swap: from the ground back into the air, whatever mode PX4 chose meanwhile."""
        self.authority.expect(BEFORE_OFFBOARD | {t.flight_mode}, settle_to=BEFORE_OFFBOARD)
        await self.arm_from_the_ground(t)
        await self.vehicle.takeoff(self.scenario.flight.altitude_m)
        # Stream during the climb (PX4's TAKEOFF ignores offboard setpoints), so that OFFBOARD can be
        # asked for at the handover height at once: the flight world's time back has no second for it.
        self.steering.steer(Hover())
        self.stream.start()

    async def hand_back(self, reason: str) -> None:
        """End in the autopilot's HOLD if the companion was flying the vehicle in OFFBOARD. Anything else
        stays as it is: a pilot's mode, the autopilot's own LAND, RTL or takeoff (never turned into a
        hover), a vehicle on the ground."""
        self.steering.steer(None)
        flying, self.authority.flying = self.authority.flying, False
        latest = self.vehicle.latest()
        if self.authority.released or latest is None or not latest.in_air or not latest.armed:
            return
        if reason == "telemetry_lost":
            # Nothing heard for seconds: PX4's offboard-loss failsafe has taken the vehicle, or will once
            # the stream has stopped for COM_OF_LOSS_T. A HOLD sent now could only arrive after it, on a
            # link that came back, and override it: the vehicle is left to the failsafe.
            log.info("leaving the vehicle to the autopilot's offboard-loss failsafe (%s)", reason)
            self.reporting.event("left_to_autopilot", {"mode": latest.flight_mode.value, "reason": reason})
            return
        # Not flying it: the companion's last command was LAND (its telemetry may not show it yet).
        if not flying or latest.flight_mode is not FlightMode.OFFBOARD:
            log.info("leaving the vehicle in the autopilot's %s (%s)", latest.flight_mode.value, reason)
            self.reporting.event("left_to_autopilot", {"mode": latest.flight_mode.value, "reason": reason})
            return
        self.authority.expect(set(FlightMode), settle_to={FlightMode.HOLD})
        try:
            await self.vehicle.hold()
            self.reporting.event("hold", {"reason": reason})
        except VehicleError as exc:
            log.error("could not hand the vehicle back in HOLD: %s", exc)

    async def watch_modes(self, on_takeover: Callable[[str], None]) -> None:
        """Every snapshot: feed the clock, report mode changes, and judge who has the vehicle (after a gap
        in the telemetry, a mode the companion did not ask for is the lost link's: `LinkGaps`)."""
        mode: FlightMode | None = None
        gaps = LinkGaps()
        async for t in self.vehicle.telemetry():
            self.clock.observe(t.autopilot_time_s, t.received_wall_s)
            if t.flight_mode is not mode:
                if mode is not None:
                    self.reporting.event("mode", {"from": mode.value, "to": t.flight_mode.value})
                mode = t.flight_mode
            after_gap_s = gaps.seen(t.received_wall_s, self.clock.speedup)
            takeover = self.authority.observe(t.flight_mode, t.armed, t.in_air, after_link_gap_s=after_gap_s,
                                              received_wall_s=t.received_wall_s)
            if takeover is not None:
                self.steering.steer(None)
                details: dict[str, object] = {"mode": t.flight_mode.value, "message": takeover.describe()}
                if takeover.link_gap_s is not None:
                    details |= {"gap_s": round(takeover.link_gap_s, 3), "armed": t.armed}
                self.reporting.event(takeover.kind, details)
                on_takeover(takeover.outcome)
