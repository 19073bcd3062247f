"""The charge loop: from the depleted slot to the slot at which the route resumes.

`companion.flight.return_to_charge.ReturnToCharge` decides (a pure state machine); this loop shows it
the vehicle every `RTC_TICK_S`, carries out its instructions through `Manoeuvres` and the steering,
reports its phases, and records the slots spent away.

It keeps the flight world's slot counts (docs/flight-world.md, `policies.world.flight`): over the
station it hands over to LAND no earlier than the plan's `land_command_s` after the leaving slot
began (so that the vehicle docks in the middle of its last out slot), and it resumes the route
exactly `back_slots` after the slot boundary the swap ended on (hovering at the point left if it is
early), so that a charge takes `out_slots + N + back_slots` slots as the model says. Each leg, to
the station and back, flies the plan the flight world costs it by (`plan_transit`, from where the
vehicle is as the leg begins): flown to a point instead, at full speed while the climb lasts, the
leg back cost a unit or two more than the model's, and the route resumed that much below its
`return_energy`.
"""

from __future__ import annotations

import asyncio
import math

from companion.flight.manoeuvres import Manoeuvres
from companion.flight.record import FlightLog, SlotRecord
from companion.flight.return_to_charge import Do, Observation, Phase, ReturnToCharge, RoutePoint
from companion.flight.state_mapping import FlightState, StateMapper, battery_at
from companion.flight.steering import AlongTransit
from companion.vehicle.interface import Telemetry
from policies.exact.evaluation import model_of
from policies.world.flight import flight_away, plan_transit
from policies.world.route import energy_units
from policies.world.scenario import Scenario

RTC_TICK_S = 0.02
"""Wall seconds between two looks at the vehicle during return-to-charge."""


def observe(scenario: Scenario, t: Telemetry) -> Observation:
    fraction = battery_at(t, t.autopilot_time_s)
    full = fraction is not None and math.isfinite(fraction) and energy_units(scenario, fraction) >= scenario.E
    speed = math.hypot(t.velocity_north_mps, t.velocity_east_mps)
    return Observation(t.north_m, t.east_m, t.down_m, speed, t.in_air, full)


async def fly_charge(k: int, state: FlightState, faults: tuple[str, ...], manoeuvres: Manoeuvres,
                     flight_log: FlightLog, mapper: StateMapper) -> int:
    """Fly the charge from the depleted slot k; returns the slot at which the route resumes."""
    s, steering, clock = manoeuvres.scenario, manoeuvres.steering, manoeuvres.clock
    slot_s = s.uav.slot_s
    # Depleted: the model's energy 0, or earlier, when the charge left only just gets home (home_reserve).
    flight_log.record(SlotRecord(k, k * slot_s, "depleted", state.global_location, state.cell,
                                 state.location, state.energy, None, round(state.along_m, 3),
                                 round(state.cross_m, 3), faults))
    centre = steering.to_location_centre(state.global_location)
    left_at = RoutePoint(state.global_location, steering.route.location_centre_along_m(state.global_location),
                         centre.north_m, centre.east_m)
    rtc = ReturnToCharge(s, left_at)
    g = state.global_location
    world, leg = model_of(s, "flight"), flight_away(s).legs[g]
    swapped_slot: int | None = None
    offboard = True
    legs: dict[Phase, AlongTransit] = {}
    while True:
        t = manoeuvres.latest()
        manoeuvres.check_link(t)  # a link lost while flying there or back ends the flight (telemetry_lost)
        instruction = rtc.step(observe(s, t))
        for event in rtc.take_events():
            manoeuvres.reporting.event("return_to_charge", {"phase": event.phase.value, "slot": k,
                                                            "autopilot_time_s": round(clock.now(), 3),
                                                            **event.details})
        if instruction.do is Do.FLY_TO:
            # Each leg flies the flight world's plan from where the vehicle is when the leg begins.
            if rtc.phase not in legs:
                legs[rtc.phase] = AlongTransit(plan_transit(
                    s, (t.north_m, t.east_m, -t.down_m), (t.velocity_north_mps, t.velocity_east_mps),
                    (instruction.target_north_m, instruction.target_east_m,
                     s.flight.altitude_m if instruction.target_altitude_m is None
                     else instruction.target_altitude_m)), clock.now())
            course = legs[rtc.phase]
            if offboard:
                steering.steer(course)
            else:
                await manoeuvres.start_offboard(course)
                offboard = True
        elif instruction.do is Do.LAND:
            # Over the station at the handover height (still steered there): land on the plan's time.
            await clock.sleep_until(k * slot_s + leg.land_command_s)
            await manoeuvres.land()
            offboard = False
        elif instruction.do is Do.TAKE_OFF:
            # The swap ends on a slot boundary (sitl_mock.station); it is seen within the slot.
            swapped_slot = math.floor(clock.now() / slot_s + 1e-6)
            await manoeuvres.take_off_again(t)
        elif instruction.do is Do.RESUME:
            break
        await asyncio.sleep(RTC_TICK_S)
    resume = math.ceil(clock.now() / slot_s)
    if swapped_slot is not None:
        resume = max(resume, swapped_slot + int(world.back_slots[g]))
    for away in range(k + 1, resume):
        flight_log.record(SlotRecord(away, away * slot_s, "away"))
    flight_log.result.charges += 1
    flight_log.result.away_slots.append(resume - k)
    # The flight world says what the battery holds on resuming (full, less the flight back), but
    # only within the reading's resolution: a whole leg's cost, flown, is known less well than a
    # slot's (the plan flown resumes 1-2 units above `return_energy` about one charge in six).
    mapper.expect_energy(int(world.return_energy[g]), tolerance=0)
    mapper.expect_location(g)
    # Hover at the point left until the slot starts.
    steering.steer(centre)
    return resume
