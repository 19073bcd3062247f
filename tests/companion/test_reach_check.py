"""The jump rule's one owner (`ReachCheck`), which the setpoint guard and the slot reading both judge by."""

from __future__ import annotations

import pytest

from companion.flight.state_mapping import JUMPS_BELIEVED_AFTER, Reach, ReachCheck, jump_reach_m

SPEED = 5.0
"""Top speed: reach = 3 · 5 m/s · elapsed + 2 m."""


def started() -> ReachCheck:
    check = ReachCheck(SPEED)
    assert check.judge(0.0, 0.0, 0.0) is Reach.WITHIN  # the first position is the last plausible one
    return check


def test_the_reach_grows_with_the_time_since_the_last_plausible_position() -> None:
    assert jump_reach_m(SPEED, 0.1) == pytest.approx(3.5)
    check = started()
    assert check.judge(0.1, 3.4, 0.0) is Reach.WITHIN
    assert check.last == (0.1, 3.4, 0.0)
    assert check.judge(0.2, 3.4, 3.6) is Reach.JUMP  # 3.6 m in 0.1 s: out of reach
    assert check.judge(10.1, 100.0, 0.0) is Reach.WITHIN  # 96.6 m in 10 s: within 152 m


def test_a_jump_is_believed_only_after_enough_in_a_row_and_never_moves_the_last_position() -> None:
    check = started()
    for i in range(1, JUMPS_BELIEVED_AFTER):
        assert check.judge(0.1 * i, 50.0, 0.0) is Reach.JUMP
        assert check.out_of_reach == i
    assert check.judge(0.1 * JUMPS_BELIEVED_AFTER, 50.0, 0.0) is Reach.BELIEVED
    assert check.judge(0.1 * (JUMPS_BELIEVED_AFTER + 1), 50.0, 0.0) is Reach.BELIEVED  # until told
    assert check.last == (0.0, 0.0, 0.0)
    check.believe(0.5, 50.0, 0.0)
    assert (check.last, check.out_of_reach) == ((0.5, 50.0, 0.0), 0)
    assert check.judge(0.6, 50.5, 0.0) is Reach.WITHIN


def test_a_plausible_position_ends_a_run_out_of_reach() -> None:
    check = started()
    assert check.judge(0.1, 50.0, 0.0) is Reach.JUMP
    assert check.judge(0.2, 0.5, 0.0) is Reach.WITHIN
    assert check.out_of_reach == 0
    for i in range(1, JUMPS_BELIEVED_AFTER):  # the run starts again from one
        assert check.judge(0.2 + 0.1 * i, 50.0, 0.0) is Reach.JUMP


def test_an_older_position_says_nothing_and_changes_nothing() -> None:
    check = started()
    assert check.judge(1.0, 1.0, 0.0) is Reach.WITHIN
    assert check.judge(1.1, 80.0, 0.0) is Reach.JUMP
    assert check.judge(0.5, 80.0, 0.0) is Reach.OLDER  # far, but older: no jump counted
    assert (check.last, check.out_of_reach) == ((1.0, 1.0, 0.0), 1)


def test_take_moves_the_last_position_and_keeps_the_run() -> None:
    check = started()
    assert check.judge(0.1, 50.0, 0.0) is Reach.JUMP
    check.take(0.05, 1.0, 0.0)
    assert (check.last, check.out_of_reach) == ((0.05, 1.0, 0.0), 1)
    assert check.judge(0.15, 60.0, 0.0) is Reach.JUMP  # judged against the taken position
    assert check.out_of_reach == 2
