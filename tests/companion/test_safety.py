"""Who has the vehicle: a mode the companion did not ask for is a takeover, and it is final."""

from __future__ import annotations

import pytest

from companion.flight.safety import LINK_LOST_S, LINK_RECOVERY_S, Authority, LinkGaps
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


def test_a_gap_in_the_telemetry_is_seen_and_remembered_for_the_next_heartbeat() -> None:
    gaps = LinkGaps()
    # Snapshots at the position rate, in real time: no gap.
    assert [gaps.seen(t, 1.0) for t in (10.0, 10.05, 10.1, 10.9)] == [None] * 4
    # Nothing for 2 s (the link dropped), then snapshots again: each one within LINK_RECOVERY_S of the
    # first after the gap says how long the gap was (the mode is in the next heartbeat, up to a second
    # later); after that, nothing.
    assert gaps.seen(12.9, 1.0) == pytest.approx(2.0)
    for t in (13.4, 13.9, 14.4):
        assert gaps.seen(t, 1.0) == pytest.approx(2.0)
    assert gaps.seen(12.9 + LINK_RECOVERY_S, 1.0) == pytest.approx(2.0)
    assert gaps.seen(12.9 + LINK_RECOVERY_S + 0.05, 1.0) is None
    # A pause just under COM_OF_LOSS_T is no lost link.
    assert gaps.seen(14.95, 1.0) is None
    assert gaps.seen(14.95 + LINK_LOST_S - 0.01, 1.0) is None
    # Faster than real time, the autopilot's seconds count: 0.25 s of wall time at 5× is 1.25 of them,
    # and the recovery window is 0.4 s of wall time.
    assert gaps.seen(20.0, 5.0) is not None
    for k in range(1, 6):
        assert gaps.seen(20.0 + 0.05 * k, 5.0) is not None
    assert gaps.seen(20.5, 5.0) == pytest.approx(1.25)
    for k in range(1, 9):
        assert gaps.seen(20.5 + 0.05 * k, 5.0) == pytest.approx(1.25)
    assert gaps.seen(20.95, 5.0) is None


def test_a_mode_change_right_after_a_lost_link_is_the_links_loss_not_a_takeover() -> None:
    authority = Authority()
    authority.expect({FlightMode.OFFBOARD})
    authority.flying = True
    assert authority.observe(FlightMode.OFFBOARD, after_link_gap_s=2.0) is None  # nothing happened to it
    lost = authority.observe(FlightMode.POSCTL, after_link_gap_s=2.0)
    assert lost is not None and authority.released
    assert (lost.kind, lost.outcome, lost.link_gap_s) == ("link_lost", "telemetry_lost", 2.0)
    assert "link was lost for 2.0 s" in lost.describe() and "posctl" in lost.describe()
    # The same switch with the link up is someone else's; a disarm too.
    pilot = Authority()
    pilot.expect({FlightMode.OFFBOARD})
    taken = pilot.observe(FlightMode.POSCTL)
    assert taken is not None and (taken.kind, taken.outcome) == ("pilot_takeover", "pilot_takeover")
    disarmed = Authority()
    disarmed.flying = True
    off = disarmed.observe(FlightMode.HOLD, armed=False)
    assert off is not None and (off.kind, off.outcome) == ("disarmed", "disarmed")
    # A failsafe's disarm after a lost link (COM_OBL_RC_ACT 7) is the link's loss as well.
    fell = Authority()
    fell.flying = True
    dropped = fell.observe(FlightMode.HOLD, armed=False, after_link_gap_s=1.5)
    assert dropped is not None and dropped.outcome == "telemetry_lost" and "disarmed" in dropped.describe()
