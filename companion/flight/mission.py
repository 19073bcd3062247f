"""The slot loop: telemetry → state → policy → speed level → a course for the slot.

Slot k starts at autopilot time k·slot_s. At each start the loop reads the state once (the newest
snapshot carried to the slot's start), decides the speed level once, and sets the slot's course on
the steering; `SetpointStream` turns it into setpoints meanwhile. At energy 0 the charge loop
(`companion.flight.charging`) takes over until the route resumes. A watcher judges every telemetry
snapshot's flight mode (`companion.flight.safety`): a takeover, or a stop signal, ends the flight at once.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from companion.flight.charging import fly_charge
from companion.flight.guidance import SlotPlan, boundary_energy_units, speed_change_window_s
from companion.flight.home_reserve import LANDING_RESERVE, feasible, must_go_home
from companion.flight.manoeuvres import Manoeuvres, TelemetryLostError
from companion.flight.record import (
    FlightLog,
    FlightResult,
    LogReporting,
    PacketCounting,
    Reporting,
    SlotRecord,
)
from companion.flight.safety import STALE_SLOTS_TO_GIVE_UP, Authority
from companion.flight.setpoint_stream import SetpointStream
from companion.flight.speed_policy import SpeedPolicy
from companion.flight.state_mapping import FlightState, StateMapper, TelemetryFault, battery_at, carried_to
from companion.flight.steering import AlongRoute, Hover, Steering, ToPoint
from companion.vehicle.anchor import PX4_SITL_HOME
from companion.vehicle.clock import AutopilotClock
from companion.vehicle.interface import COMMAND_ANSWER_S, Telemetry, Vehicle, VehicleError
from policies.exact.evaluation import model_of
from policies.world.route import battery_fraction_per_unit
from policies.world.scenario import Scenario

log = logging.getLogger(__name__)

STATELESS_SLOTS_TO_HOLD = STALE_SLOTS_TO_GIVE_UP
"""Slots in a row without a trustworthy state before the companion gives the vehicle to HOLD."""


@dataclass(frozen=True)
class FlightConfig:
    scenario: Scenario
    policy: SpeedPolicy
    take_over: bool = False
    charges: int | None = None
    """End the flight on the route after this many charges (None: fly until stopped)."""
    max_slots: int | None = None
    speedup: float | None = None
    """Autopilot seconds per wall second, when known up front (None: measured)."""
    slot_log: Path | None = None
    station_lat_lon: tuple[float, float] = PX4_SITL_HOME
    """Where the scenario's station is on earth: the autopilot's home must be there."""
    system_id: int = 1
    """The autopilot's MAVLink system id (PX4's MAV_SYS_ID default 1): no other system is flown."""
    landing_reserve: float = LANDING_RESERVE
    """Charge every landing at the station must keep (PX4's BAT_LOW_THR)."""


class Replanning(Protocol):
    """Who may change the table between slots (`companion.adapt.Learning`, `companion fly --adapt`)."""

    def attach(self, write: Callable[[dict[str, Any]], None]) -> None: ...

    def observe(self, line: dict[str, Any]) -> None: ...

    def at_slot(self, slot: int) -> SpeedPolicy: ...

    def charge_began(self, slot: int) -> None: ...

    async def finish(self, wall_s_per_slot: float) -> None: ...


class Mission:
    def __init__(self, config: FlightConfig, vehicle: Vehicle, reporting: Reporting | None = None,
                 packets: PacketCounting | None = None, learning: Replanning | None = None) -> None:
        self.config = config
        self.policy = config.policy
        """The table flown now: the config's, or the learner's latest (it changes only between slots)."""
        self.learning = learning
        self.scenario = s = config.scenario
        # The flight world (docs/flight-world.md): which levels the battery affords from each state.
        self.world = model_of(s, "flight")
        self.affordable = self.world.flies
        self.vehicle = vehicle
        self.reporting: Reporting = reporting if reporting is not None else LogReporting()
        self.clock = AutopilotClock(config.speedup)
        self.authority = Authority()
        self.mapper = StateMapper(s)
        self.steering = Steering(s, self.clock)
        self.stream = SetpointStream(vehicle, self.clock, self.authority, self.steering)
        self.manoeuvres = Manoeuvres(s, vehicle, self.clock, self.authority, self.steering, self.stream,
                                     self.reporting, config.station_lat_lon)
        self.result = FlightResult(outcome="running")
        self.flight_log = FlightLog(self.result, self.reporting, packets, config.slot_log)
        self._home_reserve = feasible(s, config.landing_reserve)
        if not self._home_reserve:
            log.warning("scenario %s: its battery cannot get home with %.0f %% left and still fly the route; "
                        "leaving the route at the model's energy 0 only", s.name,
                        100 * config.landing_reserve)
        if learning is not None:
            self.flight_log.observers.append(learning.observe)
            learning.attach(self.flight_log.note)
        self._ended: asyncio.Future[str] | None = None
        self.stop_requested: str | None = None
        # The speed plan (companion.flight.guidance.SlotPlan): each change of level is a ramp at the
        # planned acceleration centred on its slot boundary, so it needs the speeds of the slots
        # around the one flown: `_earlier` (flown, nearest first) and those the policy will fly.
        self._window_s = speed_change_window_s(s)
        self._slots_each_side = math.ceil(self._window_s / 2 / s.uav.slot_s) + 1
        self._earlier: list[float] = []

    def stop(self, reason: str) -> None:
        """Ask the flight to end (a signal): it hands the vehicle back in HOLD."""
        log.warning("%s: ending the flight (the vehicle is handed back, each command waiting at most "
                    "%g s for the autopilot; every packet collected stays in the store)", reason,
                    COMMAND_ANSWER_S)
        if self._ended is None:
            self.stop_requested = f"stopped:{reason}"  # before the flight began: it will not begin
        else:
            self._end(f"stopped:{reason}")

    def _end(self, outcome: str) -> None:
        if self._ended is not None and not self._ended.done():
            self._ended.set_result(outcome)

    async def run(self) -> FlightResult:
        self._ended = asyncio.get_running_loop().create_future()
        if self.stop_requested is not None:
            self.result.outcome = self.stop_requested
            return self.result
        self.flight_log.open()
        watcher = asyncio.create_task(self.manoeuvres.watch_modes(self._end), name="mode-watch")
        flight = asyncio.create_task(self._fly(), name="flight")
        try:
            done, _ = await asyncio.wait({flight, self._ended}, return_when=asyncio.FIRST_COMPLETED)
            if flight not in done:
                self.result.outcome = self._ended.result()
                flight.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await flight
            elif isinstance(flight.exception(), VehicleError):
                log.error("%s", flight.exception())
                self.result.outcome = f"vehicle_error: {flight.exception()}"
            else:
                self.result.outcome = flight.result()  # raises whatever else went wrong
        finally:
            await self.manoeuvres.hand_back(self.result.outcome)
            self.result.stream = self.stream.figures()
            await self.stream.stop()
            if self.learning is not None:
                with contextlib.suppress(Exception):  # the flight's record stands without it
                    await self.learning.finish(self.clock.wall_seconds(self.scenario.uav.slot_s))
            watcher.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await watcher
            self.flight_log.close()
        self.reporting.event("flight_end", {"outcome": self.result.outcome, "charges": self.result.charges})
        return self.result

    async def _fly(self) -> str:
        await self.manoeuvres.get_on_route(self.config.take_over, self.mapper)
        return await self._slot_loop()

    async def _slot_loop(self) -> str:
        s, record = self.scenario, self.flight_log.record
        slot_s = s.uav.slot_s
        k = self.result.first_slot = math.ceil(self.clock.now() / slot_s)
        self._pre_roll(k)
        stateless = 0
        while self.config.max_slots is None or k - self.result.first_slot < self.config.max_slots:
            await self.clock.sleep_until(k * slot_s)
            k = self._catch_up(k)
            self._slot_boundary(k)
            # Stale: no telemetry for a second of the autopilot's time (a quarter second at least).
            stale = max(self.clock.wall_seconds(1.0), 0.25)
            at_start = carried_to(self.vehicle.latest(), k * slot_s)
            reading = self.mapper.read(at_start, time.monotonic(), stale)
            faults = tuple(sorted(f.name.lower() for f in reading.faults))
            state = reading.state
            if state is None:
                record(SlotRecord(k, k * slot_s, "no_state", faults=faults))
                self.reporting.event("telemetry_fault", {"slot": k, "faults": list(faults)})
                self.steering.steer(Hover())
                stateless += 1
                if stateless >= STATELESS_SLOTS_TO_HOLD:
                    return "telemetry_lost"
                k += 1
                continue
            stateless = 0
            if self.steering.jump_guard.jumped or TelemetryFault.JUMP in reading.faults:
                # A position that teleports cannot be flown on: the autopilot holds, the flight ends.
                record(SlotRecord(k, k * slot_s, "no_state", faults=faults))
                self.reporting.event("position_jump", {"slot": k, "along_m": round(state.along_m, 2)})
                log.error("the position jumped faster than the vehicle can fly: handing it to HOLD")
                return "position_jump"
            if faults:
                self.reporting.event("telemetry_fault", {"slot": k, "faults": list(faults)})
            level = self.policy.speed_level(state.global_location, state.energy)
            # Leave when the flight world says the level is not affordable (its reserve by location,
            # docs/flight-world.md), or when the battery as read would not get home with PX4's LOW
            # threshold unused (companion.flight.home_reserve: a guard beside the model's reserve).
            if (not self._affords(state.global_location, state.energy, level)
                    or self._must_go_home(at_start, state, reading.faults)):
                if self.learning is not None:
                    self.learning.charge_began(k)
                try:
                    k = await fly_charge(k, state, faults, self.manoeuvres, self.flight_log, self.mapper)
                except TelemetryLostError as exc:
                    log.error("%s", exc)
                    self.reporting.event("link_lost", {"slot": k, "message": str(exc)})
                    return "telemetry_lost"
                if self.config.charges is not None and self.result.charges >= self.config.charges:
                    break
                g = state.global_location
                self._pre_roll(k, resume=(g, int(self.world.return_energy[g])))
                continue
            off_route = TelemetryFault.OFF_ROUTE in reading.faults
            self._fly_slot(k, state, level, off_route)
            record(SlotRecord(k, k * slot_s, "route", state.global_location, state.cell, state.location,
                              state.energy, level, round(state.along_m, 3), round(state.cross_m, 3), faults))
            self.mapper.expect_energy(max(state.energy - s.uav.energy_cost[level], 0))
            # Off the route the slot's speed waited: no location to expect.
            next_g = (state.global_location + s.advance[level]) % s.G
            self.mapper.expect_location(None if off_route else next_g)
            k += 1
        self.result.end_slot = k
        return "done"

    def _catch_up(self, k: int) -> int:
        """The slot to decide now: k, or the current one when this process woke whole slots late (a
        starved machine at a speedup: 0.3 s of wall time is 3 slots at speedup 10). The slots slept
        through are recorded without a state; reading slot k's state from the vehicle's present
        position would take the vehicle for a jump, and its battery for the wrong one."""
        slot_s = self.scenario.uav.slot_s
        behind = math.floor(self.clock.now() / slot_s + 1e-9) - k
        if behind < 1:
            return k
        for missed in range(k, k + behind):
            self.flight_log.record(SlotRecord(missed, missed * slot_s, "no_state", faults=("late",)))
        self.reporting.event("slot_loop_late", {"slot": k, "slots": behind})
        log.warning("slot %d: woke %d slot(s) late; deciding slot %d", k, behind, k + behind)
        self.mapper.expect_energy(None)  # the model's prediction missed those slots: the battery says
        self.mapper.expect_offsets(0.0, 0.0)
        self.mapper.expect_location(None)
        self._earlier = []
        return k + behind

    def _affords(self, g: int, e: int, level: int) -> bool:
        return bool(self.affordable[g, min(max(e, 0), self.scenario.E), level])

    def _slot_boundary(self, k: int) -> None:
        """Between slots: the only moment the table may change."""
        if self.learning is not None:
            self.policy = self.learning.at_slot(k)

    def _must_go_home(self, t: Telemetry | None, state: FlightState,
                      faults: frozenset[TelemetryFault]) -> bool:
        """Leave now, before the model's energy 0, if the charge left would not get the vehicle home with
        the landing reserve (`companion.flight.home_reserve`); the battery when it is believed, else
        the model's energy."""
        if t is None or not self._home_reserve:
            return False
        fraction = battery_at(t, t.autopilot_time_s)
        distrusted = {TelemetryFault.BATTERY_UNKNOWN, TelemetryFault.BATTERY_IMPLAUSIBLE} & faults
        if fraction is None or not math.isfinite(fraction) or distrusted:
            s = self.scenario
            fraction = s.flight.battery_reserve + state.energy * battery_fraction_per_unit(s)
        return must_go_home(self.scenario, fraction, t.north_m, t.east_m, -t.down_m,
                            self.config.landing_reserve)

    def _pre_roll(self, k: int, resume: tuple[int, int] | None = None) -> None:
        """Waiting on the route for slot k: hold the location's centre, but take the first slot's speed
        up ahead of time (as between slots), so that it is flown at its speed from its start.

        From a charge, `resume` is the state the flight world resumes in, (g, return_energy[g]): read
        now, ahead of the slot, the battery would show what hovering until the slot has yet to spend
        (and more than the flight can have left), and the speed-up would be skipped."""
        self._earlier = []  # hovering on the point
        if resume is None:
            reading = self.mapper.read(self.vehicle.latest(), time.monotonic())
            if reading.state is None or reading.state.energy == 0 or reading.faults:
                log.info("slot %d: no speed-up ahead of the slot (state %s, faults %s)", k, reading.state,
                         sorted(f.name.lower() for f in reading.faults))
                return
            resume = (reading.state.global_location, reading.state.energy)
        g, e = resume
        self._slot_boundary(k)
        level = self.policy.speed_level(g, e)
        later = self._planned_speeds(g, e, level)
        self._steer_slot(k - 1, g, speed=0.0, ahead=[self.scenario.uav.speeds_mps[level], *later])

    def _fly_slot(self, k: int, state: FlightState, level: int, off_route: bool) -> None:
        s = self.scenario
        if off_route:
            # Back to the route first (to the point it is closest to); the slot's speed waits.
            self.steering.steer(ToPoint(*self.steering.route.point_at(state.along_m)))
            self._earlier = []
            return
        ahead = self._planned_speeds(state.global_location, state.energy, level)
        self._steer_slot(k, state.global_location, speed=s.uav.speeds_mps[level], ahead=ahead,
                         along_m=state.along_m)

    def _planned_speeds(self, g: int, e: int, level: int) -> list[float]:
        """The speeds of the slots after the one flown from (g, e) at `level`, as the policy will fly
        them (positions and energy are deterministic under it); 0 from the slot it will leave in."""
        s, speeds = self.scenario, []
        for _ in range(self._slots_each_side):
            g, e = (g + s.advance[level]) % s.G, e - s.uav.energy_cost[level]
            level = self.policy.speed_level(g, e) if e > 0 else 0
            if e <= 0 or not self._affords(g, e, level):
                break
            speeds.append(s.uav.speeds_mps[level])
        return speeds + [0.0] * (self._slots_each_side - len(speeds))

    def _steer_slot(self, k: int, g: int, *, speed: float, ahead: list[float],
                    along_m: float | None = None) -> None:
        """Fly slot k from the centre of location g (`along_m`: where the UAV is, if read)."""
        slot_s = self.scenario.uav.slot_s
        centre = self.steering.route.location_centre_along_m(g)
        plan = SlotPlan(start_s=k * slot_s, start_along_m=centre, speed_mps=speed, duration_s=slot_s,
                        next_speed_mps=ahead[0], later_mps=tuple(ahead[1:]),
                        earlier_mps=tuple(self._earlier), window_s=self._window_s)
        self.steering.steer(AlongRoute(plan, centre if along_m is None else along_m))
        self.mapper.expect_offsets(plan.boundary_offset_m, boundary_energy_units(plan, self.scenario))
        self._earlier = [speed, *self._earlier][: self._slots_each_side]
