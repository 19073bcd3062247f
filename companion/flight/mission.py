"""The slot loop: telemetry → state → policy → speed level → setpoints, with return-to-charge.

Slot k starts at autopilot time k·slot_s. At each start the loop reads the state once, decides the
speed level once, and hands guidance a plan for the slot; `SetpointStream` streams it meanwhile.
A watcher judges every telemetry snapshot's flight mode (`companion.flight.safety`): a takeover, or a stop
signal, ends the flight at once.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from companion.flight.guidance import Guidance, Setpoint, SlotPlan
from companion.flight.record import FlightResult, LogReporting, PacketCounting, Reporting, SlotRecord
from companion.flight.return_to_charge import TAKEOFF_HANDOVER_M, Do, Observation, ReturnToCharge, RoutePoint
from companion.flight.safety import Authority
from companion.flight.setpoint_stream import SetpointStream
from companion.flight.speed_policy import SpeedPolicy
from companion.flight.state_mapping import FlightState, JumpGuard, StateMapper, TelemetryFault
from companion.vehicle.clock import AutopilotClock
from companion.vehicle.interface import FlightMode, Telemetry, Vehicle, VehicleError
from policies.world.route import energy_units
from policies.world.scenario import Scenario

log = logging.getLogger(__name__)

# Slots in a row without a trustworthy state before the companion gives the vehicle to HOLD.
STATELESS_SLOTS_TO_HOLD = 3
TAKEOFF_TIMEOUT_S = 60.0
"""Autopilot seconds allowed to climb to the route's altitude."""
RTC_TICK_S = 0.02
"""Wall seconds between two looks at the vehicle during return-to-charge."""

BEFORE_OFFBOARD = {FlightMode.READY, FlightMode.HOLD, FlightMode.TAKEOFF, FlightMode.UNKNOWN}


@dataclass(frozen=True)
class FlightConfig:
    scenario: Scenario
    policy: SpeedPolicy
    take_over: bool = False
    charges: int | None = None
    """End the flight on the route after this many charges (None: fly until stopped)."""
    max_slots: int | None = None
    time_scale: float | None = None
    slot_log: Path | None = None


class Mission:
    def __init__(self, config: FlightConfig, vehicle: Vehicle, reporting: Reporting | None = None,
                 packets: PacketCounting | None = None) -> None:
        self.config = config
        self.scenario = config.scenario
        self.vehicle = vehicle
        self.reporting: Reporting = reporting if reporting is not None else LogReporting()
        self.packets = packets
        self.clock = AutopilotClock(config.time_scale)
        self.authority = Authority()
        self.mapper = StateMapper(config.scenario)
        self.jump_guard = JumpGuard(config.scenario)
        self.guidance = Guidance(config.scenario)
        self.stream = SetpointStream(vehicle, self.clock, self.authority)
        self.result = FlightResult(outcome="running")
        self._ended: asyncio.Future[str] | None = None
        self.stop_requested: str | None = None
        self._along_hint: float | None = None
        self._slot_log: Any = None

    # -- the outside world ends the flight ---------------------------------------------------------------
    def stop(self, reason: str) -> None:
        """Ask the flight to end (a signal): it hands the vehicle back in HOLD."""
        if self._ended is None:
            self.stop_requested = f"stopped:{reason}"  # before the flight began: it will not begin
        elif not self._ended.done():
            self._ended.set_result(f"stopped:{reason}")

    async def _watch(self) -> None:
        mode: FlightMode | None = None
        async for t in self.vehicle.telemetry():
            self.clock.observe(t.autopilot_time_s, t.received_wall_s)
            if t.flight_mode is not mode:
                if mode is not None:
                    self.reporting.event("mode", {"from": mode.value, "to": t.flight_mode.value})
                mode = t.flight_mode
            takeover = self.authority.observe(t.flight_mode)
            if takeover is not None:
                self.stream.steer = None
                self.reporting.event("pilot_takeover", {"mode": t.flight_mode.value,
                                                        "message": takeover.describe()})
                if self._ended is not None and not self._ended.done():
                    self._ended.set_result("pilot_takeover")

    # -- the flight ------------------------------------------------------------------------------------
    async def run(self) -> FlightResult:
        loop = asyncio.get_running_loop()
        self._ended = loop.create_future()
        if self.stop_requested is not None:
            self.result.outcome = self.stop_requested
            return self.result
        if self.config.slot_log is not None:
            self._slot_log = self.config.slot_log.open("w", encoding="utf-8")
        watcher = asyncio.create_task(self._watch(), name="mode-watch")
        flight = asyncio.create_task(self._fly(), name="flight")
        try:
            done, _ = await asyncio.wait({flight, self._ended}, return_when=asyncio.FIRST_COMPLETED)
            if flight in done:
                exc = flight.exception()
                if isinstance(exc, VehicleError):
                    log.error("%s", exc)
                    self.result.outcome = f"vehicle_error: {exc}"
                elif exc is not None:
                    raise exc
                else:
                    self.result.outcome = flight.result()
            else:
                self.result.outcome = self._ended.result()
                flight.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await flight
        finally:
            await self._hand_back()
            self.result.stream = self.stream.figures()
            await self.stream.stop()
            watcher.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await watcher
            if self._slot_log is not None:
                self._slot_log.close()
        self.reporting.event("flight_end", {"outcome": self.result.outcome, "charges": self.result.charges})
        return self.result

    async def _hand_back(self) -> None:
        """End in the autopilot's HOLD, unless a pilot has the vehicle (then: hands off)."""
        self.stream.steer = None
        latest = self.vehicle.latest()
        if self.authority.released or latest is None or not latest.in_air:
            return
        self.authority.expect(set(FlightMode), settle_to={FlightMode.HOLD})
        try:
            await self.vehicle.hold()
            self.reporting.event("hold", {"reason": self.result.outcome})
        except VehicleError as exc:
            log.error("could not hand the vehicle back in HOLD: %s", exc)

    async def _fly(self) -> str:
        await self.vehicle.wait_healthy()
        await self._wait(lambda t: math.isfinite(t.autopilot_time_s), timeout_s=10.0, what="telemetry")
        await self._wait(lambda _: self.clock.started, timeout_s=10.0, what="the autopilot's clock")
        t = self._latest()
        if self.config.take_over:
            if not t.in_air:
                raise VehicleError("--take-over: the vehicle is not flying")
            self.reporting.event("take_over", {"mode": t.flight_mode.value})
        else:
            if t.in_air:
                raise VehicleError("the vehicle is already flying; pass --take-over to take it over")
            await self._take_off()
        # Reach the route: the centre of the nearest location (location 0 when starting from the ground).
        reading = self.mapper.read(t := self._latest(), time.monotonic())
        g = reading.state.global_location if self.config.take_over and reading.state else 0
        entry = self._location_centre(g)
        await self._start_offboard(lambda tt: self._to_point(entry, tt))
        await self._fly_to(entry)
        self.reporting.event("on_route", {"g": g})
        return await self._slot_loop()

    async def _take_off(self) -> None:
        self.authority.expect(BEFORE_OFFBOARD | {self._latest().flight_mode})
        await self.vehicle.arm()
        await self.vehicle.takeoff(self.scenario.flight.altitude_m)
        self.reporting.event("takeoff", {"altitude_m": self.scenario.flight.altitude_m})
        handover = min(TAKEOFF_HANDOVER_M, self.scenario.flight.altitude_m - 1.0)
        await self._wait(lambda t: t.in_air and -t.down_m >= handover,
                         timeout_s=self.clock.wall_seconds(TAKEOFF_TIMEOUT_S), what="the takeoff")

    async def _start_offboard(self, steer: Callable[[Telemetry], Setpoint]) -> None:
        before = (self.authority.expected or frozenset(BEFORE_OFFBOARD)) | {self._latest().flight_mode}
        self.authority.expect(before | {FlightMode.OFFBOARD}, settle_to={FlightMode.OFFBOARD})
        first = steer(self._latest())
        await self.vehicle.start_offboard(first.north_mps, first.east_mps, first.down_mps, first.yaw_deg)
        self.stream.steer = steer
        self.stream.start()
        await self._wait(lambda t: t.flight_mode is FlightMode.OFFBOARD, timeout_s=5.0, what="OFFBOARD")
        self.reporting.event("offboard", {})

    # -- slots -----------------------------------------------------------------------------------
    async def _slot_loop(self) -> str:
        s = self.scenario
        slot_s = s.uav.slot_s
        k = math.ceil(self.clock.now() / slot_s)
        self.result.first_slot = k
        self._pre_roll(k)
        stateless = 0
        while True:
            if self.config.max_slots is not None and k - self.result.first_slot >= self.config.max_slots:
                self.result.end_slot = k
                return "done"
            await self.clock.sleep_until(k * slot_s)
            # Stale: no telemetry for a second of the autopilot's time (a quarter second at least).
            stale = max(self.clock.wall_seconds(1.0), 0.25)
            reading = self.mapper.read(self._at(self.vehicle.latest(), k * slot_s), time.monotonic(), stale)
            faults = tuple(sorted(f.name.lower() for f in reading.faults))
            if reading.state is None:
                stateless += 1
                self._record(SlotRecord(k, k * slot_s, "no_state", faults=faults))
                self.reporting.event("telemetry_fault", {"slot": k, "faults": list(faults)})
                self.stream.steer = lambda tt: self.guidance.hover(tt.down_m)
                if stateless >= STATELESS_SLOTS_TO_HOLD:
                    return "telemetry_lost"
                k += 1
                continue
            stateless = 0
            state = reading.state
            if self.jump_guard.jumped or TelemetryFault.JUMP in reading.faults:
                # A position that teleports cannot be flown on: the autopilot holds, the flight ends.
                self._record(SlotRecord(k, k * slot_s, "no_state", faults=faults))
                self.reporting.event("position_jump", {"slot": k, "along_m": round(state.along_m, 2)})
                log.error("the position jumped faster than the vehicle can fly: handing it to HOLD")
                return "position_jump"
            if faults:
                self.reporting.event("telemetry_fault", {"slot": k, "faults": list(faults)})
            if state.energy == 0:
                k = await self._return_to_charge(k, state, faults)
                if self.config.charges is not None and self.result.charges >= self.config.charges:
                    self.result.end_slot = k
                    return "done"
                self._pre_roll(k)
                continue
            level = self.config.policy.speed_level(state.global_location, state.energy)
            self._fly_slot(k, state, level, TelemetryFault.OFF_ROUTE in reading.faults)
            self._record(self._route_record(k, state, level, faults))
            self.mapper.expect_energy(max(state.energy - s.uav.energy_cost[level], 0))
            k += 1

    def _pre_roll(self, k: int) -> None:
        """Waiting on the route for slot k: hold the location's centre, but take the first slot's speed
        up ahead of time (as between slots), so that it is flown at its speed from its start."""
        s = self.scenario
        reading = self.mapper.read(self.vehicle.latest(), time.monotonic())
        if reading.state is None or reading.state.energy == 0 or reading.faults:
            return
        state = reading.state
        level = self.config.policy.speed_level(state.global_location, state.energy)
        plan = SlotPlan(start_s=(k - 1) * s.uav.slot_s,
                        start_along_m=(state.global_location + 0.5) * s.route.location_step_m,
                        speed_mps=0.0, duration_s=s.uav.slot_s, next_speed_mps=s.uav.speeds_mps[level])
        self._along_hint = state.along_m
        self.stream.steer = lambda tt: self._along(plan, tt)

    def _fly_slot(self, k: int, state: FlightState, level: int, off_route: bool) -> None:
        s = self.scenario
        if off_route:
            # Back to the route first (to the point it is closest to); the slot's speed waits.
            target = self.guidance.route.point_at(state.along_m)
            self.stream.steer = lambda tt: self._to_point(target, tt)
            return
        # Where the model says this slot ends, and what the policy will decide there.
        next_g = (state.global_location + s.advance[level]) % s.G
        next_e = state.energy - s.uav.energy_cost[level]
        next_speed = s.uav.speeds_mps[self.config.policy.speed_level(next_g, next_e)] if next_e > 0 else 0.0
        plan = SlotPlan(
            start_s=k * s.uav.slot_s,
            start_along_m=(state.global_location + 0.5) * s.route.location_step_m,
            speed_mps=s.uav.speeds_mps[level],
            duration_s=s.uav.slot_s,
            next_speed_mps=next_speed,
        )
        self._along_hint = state.along_m
        self.stream.steer = lambda tt: self._along(plan, tt)

    def _along(self, plan: SlotPlan, t: Telemetry) -> Setpoint:
        if not self.jump_guard.plausible(t):
            return self.guidance.hover(t.down_m)
        along = self.guidance.route.project(t.north_m, t.east_m, near_along_m=self._along_hint).along_m
        self._along_hint = along
        return self.guidance.along_route(plan, self.clock.now(), t.north_m, t.east_m, t.down_m, along)

    def _to_point(self, target: tuple[float, float], t: Telemetry, altitude_m: float | None = None
                  ) -> Setpoint:
        if not self.jump_guard.plausible(t):
            return self.guidance.hover(t.down_m)
        return self.guidance.to_point(target[0], target[1], t.north_m, t.east_m, t.down_m,
                                      altitude_m=altitude_m)

    def _route_record(self, k: int, state: FlightState, level: int, faults: tuple[str, ...]) -> SlotRecord:
        return SlotRecord(k, k * self.scenario.uav.slot_s, "route", state.global_location, state.cell,
                          state.location, state.energy, level, round(state.along_m, 3),
                          round(state.cross_m, 3), faults)

    def _record(self, record: SlotRecord) -> None:
        self.result.records.append(record)
        report = {key: value for key, value in asdict(record).items() if value not in (None, ())}
        if record.slot - 1 >= (self.result.first_slot or 0) and self.packets is not None:
            report["packets_previous_slot"] = self.packets.packets_in_slot(record.slot - 1)
        self.reporting.slot(report)
        if self._slot_log is not None:
            self._slot_log.write(json.dumps(asdict(record)) + "\n")
            self._slot_log.flush()

    # -- return to charge --------------------------------------------------------------------------------
    async def _return_to_charge(self, k: int, state: FlightState, faults: tuple[str, ...]) -> int:
        """Fly the charge from the depleted slot k; returns the slot at which the route resumes."""
        s = self.scenario
        slot_s = s.uav.slot_s
        self._record(SlotRecord(k, k * slot_s, "depleted", state.global_location, state.cell, state.location,
                                0, None, round(state.along_m, 3), round(state.cross_m, 3), faults))
        centre = self._location_centre(state.global_location)
        rtc = ReturnToCharge(s, RoutePoint(state.global_location, (state.global_location + 0.5)
                                           * s.route.location_step_m, centre[0], centre[1]))
        offboard = True
        while True:
            t = self._latest()
            fraction = t.battery_fraction
            full = fraction is not None and math.isfinite(fraction) and energy_units(s, fraction) >= s.E
            speed = math.hypot(t.velocity_north_mps, t.velocity_east_mps)
            instruction = rtc.step(Observation(t.north_m, t.east_m, t.down_m, speed, t.in_air, full))
            for event in rtc.take_events():
                self.reporting.event("return_to_charge", {"phase": event.phase.value, "slot": k,
                                                          "autopilot_time_s": round(self.clock.now(), 3),
                                                          **event.details})
            if instruction.do is Do.FLY_TO:
                target = (instruction.target_north_m, instruction.target_east_m)
                height = instruction.target_altitude_m
                steer = functools.partial(self._to_point, target, altitude_m=height)
                if offboard:
                    self.stream.steer = steer
                else:
                    await self._start_offboard(steer)
                    offboard = True
            elif instruction.do is Do.LAND:
                self.stream.steer = None
                landed_modes = {FlightMode.LAND, FlightMode.HOLD, FlightMode.READY}
                self.authority.expect(landed_modes | {FlightMode.OFFBOARD}, settle_to=landed_modes)
                await self.vehicle.land()
                offboard = False
            elif instruction.do is Do.TAKE_OFF:
                self.authority.expect(BEFORE_OFFBOARD | {FlightMode.LAND}, settle_to=BEFORE_OFFBOARD)
                if t.flight_mode is FlightMode.LAND:
                    # PX4 does not arm in LAND; HOLD first, as a pilot would.
                    await self.vehicle.hold()
                if not t.armed:
                    await self.vehicle.arm()
                await self.vehicle.takeoff(s.flight.altitude_m)
            elif instruction.do is Do.RESUME:
                break
            await asyncio.sleep(RTC_TICK_S)
        resume = math.ceil(self.clock.now() / slot_s)
        for away in range(k + 1, resume):
            self._record(SlotRecord(away, away * slot_s, "away"))
        self.result.charges += 1
        self.result.away_slots.append(resume - k)
        self.mapper.expect_energy(None)
        # Hover at the point left until the slot starts.
        self.stream.steer = lambda tt: self._to_point(centre, tt)
        return resume

    # -- helpers -------------------------------------------------------------------------------------
    @staticmethod
    def _at(t: Telemetry | None, autopilot_s: float) -> Telemetry | None:
        """The snapshot carried to `autopilot_s`: forward when it is older (position comes at 20 Hz of
        the autopilot's time at best, less under a speedup), back when the loop woke a little late and
        a newer one is in. Position at its velocity, battery at its reported current."""
        if t is None or not math.isfinite(t.autopilot_time_s):
            return t
        age = autopilot_s - t.autopilot_time_s
        if not -1.0 < age < 1.0 or age == 0.0:
            return t
        fraction = t.battery_fraction
        if fraction is not None and math.isfinite(t.battery_drain_per_s):
            fraction -= t.battery_drain_per_s * age
        return replace(t, autopilot_time_s=autopilot_s,
                       north_m=t.north_m + t.velocity_north_mps * age,
                       east_m=t.east_m + t.velocity_east_mps * age,
                       down_m=t.down_m + t.velocity_down_mps * age,
                       battery_fraction=fraction)

    def _location_centre(self, g: int) -> tuple[float, float]:
        return self.guidance.route.point_at((g + 0.5) * self.scenario.route.location_step_m)

    def _latest(self) -> Telemetry:
        t = self.vehicle.latest()
        if t is None:
            raise VehicleError("no telemetry")
        return t

    async def _wait(self, condition: Callable[[Telemetry], bool], *, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            t = self.vehicle.latest()
            if t is not None and condition(t):
                return
            if time.monotonic() > deadline:
                raise VehicleError(f"timed out after {timeout_s:.1f} s waiting for {what}")
            await asyncio.sleep(0.01)

    async def _fly_to(self, target: tuple[float, float]) -> None:
        self.stream.steer = lambda tt: self._to_point(target, tt)

        altitude = self.scenario.flight.altitude_m

        def arrived(t: Telemetry) -> bool:
            return (math.hypot(t.north_m - target[0], t.east_m - target[1]) <= 1.0
                    and abs(-t.down_m - altitude) <= 1.0
                    and math.hypot(t.velocity_north_mps, t.velocity_east_mps) <= 1.0)

        await self._wait(arrived, timeout_s=self.clock.wall_seconds(120.0), what="the route")
