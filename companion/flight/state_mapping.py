"""Telemetry → the model's state (cell, location, energy), as SPEC.md maps it, and the sanity checks.

A reading that cannot be trusted never becomes a wild setpoint or a crash: `StateMapper.read` says what is
wrong (`TelemetryFault`) and the caller applies the stated behaviour (docs/companion.md):

- position not finite, or no telemetry for `stale_after_s` → no state this time: hover, and HOLD if
  it lasts (`companion.flight.mission`);
- a position jump faster than the vehicle can fly → the reading is ignored, the last good state kept
  (three jumps in a row are believed: the vehicle really is there);
- far off the route → a state is still given, flagged: guidance flies back to the route first;
- battery unknown (None, NaN, out of [0, 1]) → the energy predicted from the model (last energy minus
  the cost of the level flown) is used, flagged;
- battery implausible: in the air it reads more than `PLAUSIBLE_SLACK_UNITS` above that prediction
  (a rise without a swap, or a reading that does not drain: a bad monitor, PX4 SITL's battery
  stopping at SIM_BAT_MIN_PCT) → the prediction is used, flagged. Only a swap on the ground raises the
  charge (the prediction is cleared after a charge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

from companion.vehicle.interface import Telemetry
from policies.world.route import (
    Projection,
    RouteGeometry,
    battery_fraction_per_unit,
    energy_units,
    global_location,
)
from policies.world.scenario import Scenario

# A jump is a move faster than this many times the scenario's top speed (plus a margin for noise).
JUMP_SPEED_FACTOR = 3.0
JUMP_MARGIN_M = 2.0
JUMPS_BELIEVED_AFTER = 3
PLAUSIBLE_SLACK_UNITS = 2
"""Energy units a battery reading may exceed the model's prediction by, in the air, and be believed."""
ENERGY_TOLERANCE_UNITS = 1
"""How far (units) a battery reading may stray from the model's prediction and the prediction stand."""
LOCATION_TOLERANCE_STEPS = 0.75
"""How far (location steps) the UAV may be from the centre of the location the model predicts and the
prediction stand. Through a corner sharper than the slowest level can turn within the radio range
(`policies.world.corners`: triangle's 143° at 5 m/s) the vehicle brakes and comes out 3 m behind the
model's centre: read as it is, g is one location short, the next slot starts a location back, and
the flight leaves the model's path for the rest of the battery. The guidance catches up such a lag
within the slot; further off, the reading wins."""
CARRY_LIMIT_S = 1.0
"""A reading is carried forward (or back) to another time only within this many autopilot seconds."""


class TelemetryFault(Enum):
    NOT_FINITE = "position or time not finite"
    STALE = "no telemetry"
    JUMP = "position jumped"
    OFF_ROUTE = "far off the route"
    BATTERY_UNKNOWN = "battery unknown"
    BATTERY_IMPLAUSIBLE = "battery reads more than the flight can have left"


@dataclass(frozen=True)
class FlightState:
    """Where the UAV is in the model's words."""

    cell: int
    location: int
    """l, within the cell."""
    global_location: int
    """g = c·L + l."""
    energy: int
    along_m: float
    cross_m: float


@dataclass(frozen=True)
class StateReading:
    state: FlightState | None
    """None when nothing trustworthy could be read."""
    faults: frozenset[TelemetryFault]


def jump_reach_m(max_speed_mps: float, elapsed_s: float) -> float:
    """How far the vehicle can have moved in `elapsed_s`: farther is a jump."""
    return JUMP_SPEED_FACTOR * max_speed_mps * max(elapsed_s, 0.0) + JUMP_MARGIN_M


def battery_at(t: Telemetry, autopilot_s: float) -> float | None:
    """The battery fraction at `autopilot_s`, carried from its reading at the current it reported.

    BATTERY_STATUS comes at its own rate (1 Hz by PX4's default, a whole slot), so a reading is
    older than the position it arrives with. The resolution stays the reading's own (why: the
    "Battery → energy" choice in docs/companion.md).
    """
    fraction = t.battery_fraction
    read_s = t.battery_time_s if math.isfinite(t.battery_time_s) else t.autopilot_time_s
    age = autopilot_s - read_s
    if fraction is None or not math.isfinite(t.battery_drain_per_s) or not abs(age) < CARRY_LIMIT_S:
        return fraction
    return fraction - t.battery_drain_per_s * age


def carried_to(t: Telemetry | None, autopilot_s: float) -> Telemetry | None:
    """The snapshot carried to `autopilot_s`: forward when it is older (position comes at 20 Hz of the
    autopilot's time at best, less under a speedup), back when the loop woke a little late and a newer
    one is in. Position at its velocity, battery at its reported current."""
    if t is None or not math.isfinite(t.autopilot_time_s):
        return t
    age = autopilot_s - t.autopilot_time_s
    if not -CARRY_LIMIT_S < age < CARRY_LIMIT_S:
        return t
    return replace(t, autopilot_time_s=autopilot_s,
                   north_m=t.north_m + t.velocity_north_mps * age,
                   east_m=t.east_m + t.velocity_east_mps * age,
                   down_m=t.down_m + t.velocity_down_mps * age,
                   battery_fraction=battery_at(t, autopilot_s), battery_time_s=autopilot_s)


def energy_from_battery(scenario: Scenario, fraction: float, resolution: float, predicted: int | None,
                        tolerance: int = ENERGY_TOLERANCE_UNITS) -> int:
    """e from the battery fraction, settled by the model's prediction.

    The model's e stands for a true energy anywhere in [e, e + 1): a battery that sits a hair below a
    unit boundary (the climb after a swap, the guidance's small speed corrections) reads one unit
    under a model that is right, and the table would be asked at a state the model never reaches.
    So the prediction stands while the reading, within its resolution, is at most `tolerance`
    units away from it; further away, the reading wins (the value nearest the
    prediction that its resolution allows).
    """
    lowest = energy_units(scenario, fraction - resolution)
    highest = energy_units(scenario, fraction + resolution)
    if predicted is None:
        return energy_units(scenario, fraction)
    if lowest - tolerance <= predicted <= highest + tolerance:
        return predicted
    return min(max(predicted, lowest), highest)


class Reach(Enum):
    """`ReachCheck.judge`'s verdict on one position."""

    WITHIN = "within reach of the last plausible position (or the first): now the last plausible one"
    OLDER = "older than the last plausible position: says nothing about a jump"
    JUMP = "out of reach of the last plausible position"
    BELIEVED = "out of reach, JUMPS_BELIEVED_AFTER or more in a row: a jump believed"


class ReachCheck:
    """The jump rule, one owner: a position farther from the last plausible one than the vehicle can
    have flown since (`jump_reach_m`) is out of reach; `JUMPS_BELIEVED_AFTER` of them in a row are a
    jump believed; a position older than the last plausible one says nothing.

    What a believed jump, or an older position, then does is the caller's: `JumpGuard` (setpoints)
    and `StateMapper` (slot readings) each keep one, on their own stream of positions.
    """

    def __init__(self, max_speed_mps: float) -> None:
        self.max_speed_mps = max_speed_mps
        self.last: tuple[float, float, float] | None = None
        """Time, north, east of the last plausible position (None before the first)."""
        self.out_of_reach = 0
        """Positions in a row out of reach of `last`."""

    def judge(self, time_s: float, north_m: float, east_m: float) -> Reach:
        """The verdict on a (finite) position: WITHIN makes it `last` and ends a run out of reach;
        JUMP and BELIEVED count one more in the run; OLDER changes nothing."""
        if self.last is not None:
            t0, n0, e0 = self.last
            if time_s < t0:
                return Reach.OLDER
            if math.hypot(north_m - n0, east_m - e0) > jump_reach_m(self.max_speed_mps, time_s - t0):
                self.out_of_reach += 1
                return Reach.BELIEVED if self.out_of_reach >= JUMPS_BELIEVED_AFTER else Reach.JUMP
        self.believe(time_s, north_m, east_m)
        return Reach.WITHIN

    def take(self, time_s: float, north_m: float, east_m: float) -> None:
        """This position is the last plausible one, unjudged; a run out of reach goes on counting."""
        self.last = (time_s, north_m, east_m)

    def believe(self, time_s: float, north_m: float, east_m: float) -> None:
        """This position is the last plausible one and the run out of reach is over (a believed jump:
        the vehicle really is there)."""
        self.take(time_s, north_m, east_m)
        self.out_of_reach = 0


class JumpGuard:
    """Between slot readings: does each position follow from the last one at a speed the vehicle has?

    Used on every setpoint, so that a position that teleports (a GPS glitch, a reset estimator) never
    steers the vehicle: the setpoint is a hover instead, and the flight hands the vehicle to HOLD.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.max_speed = max(scenario.uav.speeds_mps)
        self._reach = ReachCheck(self.max_speed)
        self.jumped = False
        """Believed: JUMPS_BELIEVED_AFTER positions in a row out of reach of the last plausible one."""

    def plausible(self, t: Telemetry) -> bool:
        if not all(math.isfinite(x) for x in (t.north_m, t.east_m, t.autopilot_time_s)):
            return False
        verdict = self._reach.judge(t.autopilot_time_s, t.north_m, t.east_m)
        # Older than the last one judged (a link delivering late under load): it says nothing about a
        # jump, and the newer position already steers. One outlier is hovered through; a position that
        # stays away is a jump, believed as the slot reading believes one, but never steered by.
        self.jumped = self.jumped or verdict is Reach.BELIEVED
        return verdict in (Reach.WITHIN, Reach.OLDER)


class StateMapper:
    """Keeps what the checks need from one reading to the next (last good position, predicted energy)."""

    def __init__(
        self, scenario: Scenario, off_route_m: float | None = None, stale_after_s: float = 1.0
    ) -> None:
        self.scenario = scenario
        self.route = RouteGeometry.of(scenario)
        # Half a cell, or 10 m, whichever is less: beyond it the UAV is not flying the route.
        default_off_route = min(10.0, scenario.route.cell_length_m / 2)
        self.off_route_m = off_route_m if off_route_m is not None else default_off_route
        self.stale_after_s = stale_after_s
        self.max_speed = max(scenario.uav.speeds_mps)
        self._reach = ReachCheck(self.max_speed)
        self._last_along_m: float | None = None  # along the route, of the reach check's last position
        self.predicted_energy: int | None = None
        self._tolerance = ENERGY_TOLERANCE_UNITS
        self._along_offset_m = 0.0
        self._energy_offset_units = 0.0
        self.predicted_location: int | None = None

    def expect_energy(self, energy: int | None, tolerance: int = ENERGY_TOLERANCE_UNITS) -> None:
        """What the model says the energy will be at the next reading (None: no prediction), and how
        many units the battery may read away from it for it to stand (0: only within the reading's
        resolution; a slot's cost is known better than a whole flight back from the station)."""
        self.predicted_energy = energy
        self._tolerance = tolerance

    def expect_location(self, global_location: int | None) -> None:
        """Where the model says the next reading will be (None: no prediction); it stands while the
        UAV is within `LOCATION_TOLERANCE_STEPS` of that location's centre (the next reading only)."""
        self.predicted_location = global_location

    def expect_offsets(self, along_m: float, energy_units: float) -> None:
        """Where the speed plan puts the vehicle at the next reading against the model's slot end:
        `along_m` from the location centre, `energy_units` more used than the model's costs (a change
        of speed ramps across the boundary: `SlotPlan.boundary_offset_m`, `boundary_energy_units`).
        The next reading is read back to the model's state by them; later ones are not."""
        self._along_offset_m, self._energy_offset_units = along_m, energy_units

    def read(
        self, t: Telemetry | None, wall_now_s: float, stale_after_s: float | None = None
    ) -> StateReading:
        """Judge one snapshot; `stale_after_s` (wall seconds) overrides the default for this reading."""
        stale = self.stale_after_s if stale_after_s is None else stale_after_s
        # The predicted location and the plan's offsets are this reading's only, state or not.
        predicted_g, self.predicted_location = self.predicted_location, None
        along_offset_m, energy_offset_units = self._along_offset_m, self._energy_offset_units
        self._along_offset_m = self._energy_offset_units = 0.0
        if t is None or wall_now_s - t.received_wall_s > stale:
            return StateReading(None, frozenset({TelemetryFault.STALE}))
        if not all(math.isfinite(x) for x in (t.north_m, t.east_m, t.autopilot_time_s)):
            return StateReading(None, frozenset({TelemetryFault.NOT_FINITE}))
        faults: set[TelemetryFault] = set()
        north, east = t.north_m, t.east_m
        verdict = self._reach.judge(t.autopilot_time_s, north, east)
        if verdict is Reach.JUMP:  # the last good position is read instead
            assert self._reach.last is not None
            faults.add(TelemetryFault.JUMP)
            _, north, east = self._reach.last
        elif verdict is Reach.BELIEVED:
            self._reach.believe(t.autopilot_time_s, north, east)
        elif verdict is Reach.OLDER:  # not judged, but read, and what the next one is judged against
            self._reach.take(t.autopilot_time_s, north, east)
        projection: Projection = self.route.project(north, east, near_along_m=self._last_along_m)
        if verdict is not Reach.JUMP:
            self._last_along_m = projection.along_m
        if projection.cross_m > self.off_route_m:
            faults.add(TelemetryFault.OFF_ROUTE)

        fraction = battery_at(t, t.autopilot_time_s)
        if fraction is None or not math.isfinite(fraction) or not -0.05 <= fraction <= 1.05:
            faults.add(TelemetryFault.BATTERY_UNKNOWN)
            energy = self.predicted_energy if self.predicted_energy is not None else 0
        else:
            modelled = fraction + energy_offset_units * battery_fraction_per_unit(self.scenario)
            energy = energy_from_battery(self.scenario, modelled, t.battery_resolution, self.predicted_energy,
                                         self._tolerance)
            predicted = self.predicted_energy
            if t.in_air and predicted is not None and energy > predicted + PLAUSIBLE_SLACK_UNITS:
                faults.add(TelemetryFault.BATTERY_IMPLAUSIBLE)
                energy = predicted
        g = self._location(projection.along_m - along_offset_m, predicted_g, faults)
        state = FlightState(
            cell=self.scenario.cell_of(g),
            location=g % self.scenario.L,
            global_location=g,
            energy=energy,
            along_m=projection.along_m,
            cross_m=projection.cross_m,
        )
        return StateReading(state, frozenset(faults))

    def _location(self, along_m: float, predicted: int | None, faults: set[TelemetryFault]) -> int:
        """g at `along_m`, settled by the model's prediction when the UAV is near enough to it."""
        g = global_location(self.scenario, along_m)
        if predicted is None or faults & {TelemetryFault.JUMP, TelemetryFault.OFF_ROUTE}:
            return g
        length = self.route.length_m
        gap = (along_m - self.route.location_centre_along_m(predicted) + length / 2) % length - length / 2
        tolerance = LOCATION_TOLERANCE_STEPS * self.scenario.route.location_step_m
        return predicted if abs(gap) <= tolerance else g
