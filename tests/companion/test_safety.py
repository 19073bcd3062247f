"""Who has the vehicle: a mode the companion did not ask for is a takeover, and it is final."""

from __future__ import annotations

from companion.flight.safety import Authority
from companion.vehicle.interface import FlightMode


def test_entering_offboard_then_a_pilot_switch_is_a_takeover() -> None:
    authority = Authority()
    authority.expect({FlightMode.HOLD, FlightMode.OFFBOARD}, settle_to={FlightMode.OFFBOARD})
    assert authority.observe(FlightMode.HOLD) is None  # the old mode shows for a moment
    assert authority.observe(FlightMode.OFFBOARD) is None
    # Once OFFBOARD showed, HOLD is no longer ours: someone else switched.
    takeover = authority.observe(FlightMode.HOLD)
    assert takeover is not None and takeover.mode is FlightMode.HOLD
    assert authority.released
    assert "hold" in takeover.describe()


def test_nothing_is_judged_before_the_first_command() -> None:
    authority = Authority()
    assert authority.observe(FlightMode.POSCTL) is None  # found so: nobody took it from us
    assert not authority.released
    authority.expect({FlightMode.POSCTL, FlightMode.TAKEOFF, FlightMode.HOLD})  # arming from POSCTL
    assert authority.observe(FlightMode.POSCTL) is None
    assert authority.observe(FlightMode.TAKEOFF) is None
    assert not authority.released


def test_a_pilot_mode_after_our_command_is_a_takeover_and_it_is_final() -> None:
    authority = Authority()
    authority.expect({FlightMode.HOLD, FlightMode.TAKEOFF, FlightMode.OFFBOARD})
    assert authority.observe(FlightMode.POSCTL) is not None
    assert authority.released
    # Even OFFBOARD again does not give the companion the vehicle back, and no second report comes.
    authority.expect({FlightMode.OFFBOARD})
    assert authority.observe(FlightMode.OFFBOARD) is None
    assert authority.released


def test_our_own_land_is_no_takeover() -> None:
    authority = Authority()
    authority.expect({FlightMode.OFFBOARD})
    assert authority.observe(FlightMode.OFFBOARD) is None
    landed = {FlightMode.LAND, FlightMode.HOLD, FlightMode.READY}
    authority.expect(landed | {FlightMode.OFFBOARD}, settle_to=landed)
    for mode in (FlightMode.OFFBOARD, FlightMode.LAND, FlightMode.READY):
        assert authority.observe(mode) is None
    assert not authority.released
    # After landing, OFFBOARD is no longer expected.
    assert authority.observe(FlightMode.RETURN_TO_LAUNCH) is not None
