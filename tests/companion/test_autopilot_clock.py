"""The autopilot's clock as the companion reads it: its speedup over the wall clock, extrapolated."""

from __future__ import annotations

import time

import pytest

from companion.vehicle.clock import AutopilotClock


def test_the_speedup_is_measured_from_the_telemetry_stamps() -> None:
    clock = AutopilotClock()
    assert clock.speedup == 1.0  # until measured
    for i in range(11):  # an autopilot running 10× the wall clock, seen for 1 s of wall time
        clock.observe(autopilot_s=100.0 + i * 1.0, wall_s=50.0 + i * 0.1)
    assert clock.speedup == pytest.approx(10.0)
    assert clock.wall_seconds(5.0) == pytest.approx(0.5)


def test_now_extrapolates_from_the_newest_stamp() -> None:
    clock = AutopilotClock(speedup=4.0)
    wall = time.monotonic()
    clock.observe(autopilot_s=20.0, wall_s=wall - 0.25)
    assert clock.now() == pytest.approx(21.0, abs=0.05)


def test_a_given_speedup_is_kept_and_a_reboot_restarts_the_measure() -> None:
    fixed = AutopilotClock(speedup=2.0)
    for i in range(11):
        fixed.observe(10.0 + i * 5.0, i * 0.1)
    assert fixed.speedup == 2.0
    clock = AutopilotClock()
    for i in range(11):
        clock.observe(1000.0 + i * 0.1, i * 0.1)
    clock.observe(0.0, 1.1)  # the autopilot's clock went back: it rebooted
    for i in range(1, 11):
        clock.observe(i * 0.5, 1.1 + i * 0.1)
    assert clock.speedup == pytest.approx(5.0)


def test_nothing_seen_means_no_time() -> None:
    clock = AutopilotClock()
    assert not clock.started
    with pytest.raises(RuntimeError):
        clock.now()
    clock.observe(float("nan"), 1.0)
    assert not clock.started


async def test_sleep_until_wakes_at_the_autopilot_time() -> None:
    clock = AutopilotClock(speedup=10.0)
    clock.observe(0.0, time.monotonic())
    start = time.monotonic()
    await clock.sleep_until(2.0)  # 2 s of autopilot time = 0.2 s of wall time
    assert 0.18 <= time.monotonic() - start < 0.35
