"""Reading a real PX4: the battery (BAT1_CAPACITY −1, a count that disagrees), the frame anchored at
home, when to go home, who has the vehicle on the ground, and a battery that rises in flight."""

from __future__ import annotations

import builders
import pytest

from companion.flight.home_reserve import LANDING_RESERVE, feasible, fraction_to_get_home, must_go_home
from companion.flight.safety import Authority
from companion.flight.state_mapping import StateMapper, TelemetryFault
from companion.vehicle.anchor import PX4_SITL_HOME, AnchorError, Home, anchor, check_at_home
from companion.vehicle.battery import read_battery
from companion.vehicle.interface import FlightMode
from policies.world.route import battery_fraction_per_unit
from policies.world.scenario import load

PAPER, TINY = load("paper"), load("tiny")


# ----------------------------------------------------------------------------- battery
def test_a_capacity_of_minus_one_is_unknown_the_percent_is_read_and_no_drain_is_derived() -> None:
    reading = read_battery(consumed_ah=1.9, percent=62.0, current_a=40.0, capacity_mah=-1.0)
    assert (reading.fraction, reading.resolution, reading.drain_per_s, reading.source) == (
        0.62, 0.01, 0.0, "percent")


def test_the_mah_count_is_used_when_it_agrees_with_the_percent() -> None:
    reading = read_battery(consumed_ah=1.9, percent=62.0, current_a=36.0, capacity_mah=5000.0)
    assert reading.source == "capacity"
    assert reading.fraction == pytest.approx(0.62)
    assert reading.drain_per_s == pytest.approx(36.0 / 18000.0)


def test_a_count_that_disagrees_with_the_percent_is_not_used() -> None:
    # BAT1_CAPACITY set to the wrong pack: the count says 81 %, PX4's estimate 62 %.
    reading = read_battery(consumed_ah=1.9, percent=62.0, current_a=36.0, capacity_mah=10000.0)
    assert (reading.fraction, reading.source, reading.drain_per_s) == (0.62, "percent", 0.0)
    assert reading.disagreement == pytest.approx(0.19)


def test_nothing_known_is_unknown() -> None:
    assert read_battery(float("nan"), -1.0, -1.0, None).fraction is None


# ----------------------------------------------------------------------------- anchor
def test_the_scenario_is_anchored_at_home_in_the_autopilots_frame() -> None:
    # A PX4 booted on the station reads (0, 0) there; the scenario's station is at (30, 30).
    frame = anchor(Home(*PX4_SITL_HOME, 0.4, -0.2), PAPER.flight.station_ned, PX4_SITL_HOME)
    assert frame.to_scenario(0.4, -0.2) == pytest.approx(PAPER.flight.station_ned)
    assert frame.to_local(0.0, 0.0) == pytest.approx((-29.6, -30.2))  # the route's first corner
    check_at_home(PAPER.flight.station_ned, *frame.to_scenario(0.4, -0.2))


def test_home_away_from_the_station_is_refused() -> None:
    twenty_m_north = PX4_SITL_HOME[0] + 20.0 / 111_320.0
    with pytest.raises(AnchorError, match=r"20\.\d m from the station"):
        anchor(Home(twenty_m_north, PX4_SITL_HOME[1], 0.0, 0.0), PAPER.flight.station_ned, PX4_SITL_HOME)
    with pytest.raises(AnchorError, match="not known"):
        anchor(Home(float("nan"), 0.0, 0.0, 0.0), PAPER.flight.station_ned, PX4_SITL_HOME)
    with pytest.raises(AnchorError, match="from home"):
        check_at_home(PAPER.flight.station_ned, 0.0, 0.0)


# ----------------------------------------------------------------------------- home reserve
def test_going_home_from_the_farthest_corner_is_priced_and_paper_keeps_the_landing_reserve() -> None:
    corner = PAPER.flight.route_ned[0]
    cost = fraction_to_get_home(PAPER, *corner, PAPER.flight.altitude_m)
    assert 0.1 < cost < 0.35  # 12 s of descent at hover cost, 3 s of cruise, LAND from 2 m
    assert fraction_to_get_home(PAPER, *PAPER.flight.station_ned, 0.0) < cost
    assert feasible(PAPER) and not feasible(TINY)  # tiny's 12-second battery cannot
    # It leaves while one more slot at the top speed still leaves the cost and 15 %.
    one_slot = PAPER.uav.energy_cost[-1] * battery_fraction_per_unit(PAPER)
    assert not must_go_home(PAPER, cost + LANDING_RESERVE + one_slot + 0.01, *corner, 20.0)
    assert must_go_home(PAPER, cost + LANDING_RESERVE + one_slot - 0.01, *corner, 20.0)


# ----------------------------------------------------------------------------- authority
def test_px4s_own_mode_change_after_its_landing_is_no_takeover_a_disarm_in_flight_is() -> None:
    authority = Authority()
    authority.expect({FlightMode.LAND, FlightMode.HOLD}, settle_to={FlightMode.LAND})
    assert authority.observe(FlightMode.LAND) is None
    # Disarmed on the ground, PX4 goes back to OFFBOARD (UserModeIntention::onDisarm): nobody took it.
    assert authority.observe(FlightMode.OFFBOARD, armed=False, in_air=False) is None
    authority.expect({FlightMode.OFFBOARD})
    authority.flying = True
    taken = authority.observe(FlightMode.OFFBOARD, armed=False, in_air=True)
    assert taken is not None and taken.disarmed and "disarmed" in taken.describe()


# ----------------------------------------------------------------------------- plausibility
def test_a_battery_that_rises_in_flight_is_not_believed_on_the_ground_it_is() -> None:
    u = battery_fraction_per_unit(TINY)
    mapper = StateMapper(TINY)
    mapper.expect_energy(3)  # the model: 3 units left
    full = builders.telemetry(north_m=2.5, east_m=0.0, battery_fraction=1.0, battery_resolution=0.01,
                              in_air=True)
    reading = mapper.read(full, wall_now_s=full.received_wall_s)
    assert reading.state is not None and reading.state.energy == 3
    assert TelemetryFault.BATTERY_IMPLAUSIBLE in reading.faults
    # Within the slack it is believed (a reading two units above the prediction: one above is within
    # the reading's tolerance, and the prediction would stand).
    near = builders.telemetry(north_m=2.5, east_m=0.0, in_air=True, battery_resolution=1e-4,
                              battery_fraction=TINY.flight.battery_reserve + 5.5 * u)
    assert mapper.read(near, wall_now_s=near.received_wall_s).state.energy == 5  # type: ignore[union-attr]
    # On the ground a swap raises it.
    landed = builders.telemetry(north_m=2.5, east_m=0.0, battery_fraction=1.0, battery_resolution=0.01,
                                in_air=False)
    reading = mapper.read(landed, wall_now_s=landed.received_wall_s)
    # (within the 1 % reading's band, the one nearest the old prediction: 11 of 12)
    assert reading.state is not None and reading.state.energy >= TINY.E - 1
    assert TelemetryFault.BATTERY_IMPLAUSIBLE not in reading.faults
