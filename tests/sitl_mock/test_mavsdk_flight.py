"""MAVSDK 4 (a real, independently written client) flies the mock as it would fly a PX4."""

from __future__ import annotations

import asyncio
import itertools
import math
import statistics
from collections.abc import AsyncIterator, Callable
from typing import TypeVar

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, OffboardError, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync
from mock_clients import MavsdkSide

from policies.world.route import battery_fraction_per_unit
from policies.world.scenario import load

pytestmark = pytest.mark.slow  # real processes and a flight: seconds each
SPEEDUP = 5.0
T = TypeVar("T")
PAPER = load("paper")


async def first(stream: AsyncIterator[T], condition: Callable[[T], bool]) -> T:
    async for value in stream:
        if condition(value):
            return value
    raise AssertionError("stream ended")


async def wait_for(stream: AsyncIterator[T], condition: Callable[[T], bool], within_s: float) -> T:
    return await asyncio.wait_for(first(stream, condition), within_s)


def theil_sen(points: list[tuple[float, float]]) -> float:
    """The median of the slopes between every two points with distinct times."""
    return statistics.median((y1 - y0) / (t1 - t0) for (t0, y0), (t1, y1) in itertools.combinations(points, 2)
                             if t1 != t0)


async def world_samples(tel: TelemetryAsync, count: int) -> list[tuple[float, float, float]]:
    """(world time s from SYSTEM_TIME, north m, battery consumed Ah) at `count` SYSTEM_TIME updates."""
    samples = []
    last = None
    async for epoch_us in tel.subscribe_unix_epoch_time():
        if epoch_us == last:
            continue
        last = epoch_us
        pv = await tel.position_velocity_ned()
        battery = await tel.battery()
        samples.append((epoch_us / 1e6, pv.position.north_m, battery.capacity_consumed_ah))
        if len(samples) == count:
            return samples
    raise AssertionError("unix epoch stream ended")


@pytest.mark.mock(scenario="paper", speedup=SPEEDUP)
async def test_connect_arm_takeoff_offboard_battery_rtl(mavsdk_mock: MavsdkSide) -> None:
    system, mock = mavsdk_mock.system, mavsdk_mock.mock
    tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)

    health = await wait_for(tel.subscribe_health(), lambda h: h.is_armable and h.is_home_position_ok, 10)
    assert health.is_global_position_ok and health.is_local_position_ok
    assert await tel.health_all_ok()
    home = await tel.home()
    station_n, station_e = PAPER.flight.station_ned
    assert await action.get_takeoff_altitude() == pytest.approx(2.5)  # PX4's MIS_TAKEOFF_ALT
    await action.set_takeoff_altitude(PAPER.flight.altitude_m)
    assert await action.get_takeoff_altitude() == pytest.approx(PAPER.flight.altitude_m)
    battery = await tel.battery()
    assert battery.remaining_percent == pytest.approx(100.0)

    await action.arm()
    await wait_for(tel.subscribe_armed(), bool, 5)
    await action.takeoff()
    await wait_for(tel.subscribe_position(), lambda p: p.relative_altitude_m > PAPER.flight.altitude_m - 0.5,
                   60 / SPEEDUP + 10)
    await wait_for(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10)

    # Offboard needs a setpoint first, as on PX4.
    with pytest.raises(OffboardError):
        await offboard.start()
    v1 = PAPER.uav.speeds_mps[1]
    await offboard.set_velocity_ned(VelocityNedYaw(v1, 0.0, 0.0, 0.0))
    await offboard.start()
    await wait_for(tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD, 5)
    await wait_for(tel.subscribe_velocity_ned(), lambda v: abs(v.north_m_s - v1) < 0.05, 20)

    # Steady at speed level 1: distance per world second is v_1, battery per second m_1 units.
    # Faster SYSTEM_TIME and BATTERY_STATUS (SET_MESSAGE_INTERVAL, world time) sharpen the samples.
    # 5 Hz of world time is 25 Hz on the wall at speedup 5, a period of four of the mock's 100 Hz
    # ticks: a starved mock (ticks 11-25 ms apart) keeps that cadence, where 10 Hz (50 Hz, two ticks,
    # the mock's MAX_WALL_HZ) came once a tick and stretched 30 intervals to 3.45 world s.
    await tel.set_rate_unix_epoch_time(5.0)
    await tel.set_rate_battery(5.0)
    # The interval asked, judged by the median: a starved client misses some (one loaded run's first
    # four were 0.70, 0.35, 0.41, 0.25 s, then 0.2 s), which stretched the span of 30 to 8.8 s.
    samples = await world_samples(tel, 31)
    intervals = [round(b[0] - a[0], 3) for a, b in itertools.pairwise(samples)]
    assert statistics.median(intervals) == pytest.approx(0.2, rel=0.1), intervals
    # Rates as slopes over all the samples (Theil-Sen): each position and battery is the next one
    # after its SYSTEM_TIME, and a starved client read one 0.8 world s late, 27 % of 3 s between the ends.
    assert theil_sen([(t, n) for t, n, _ in samples]) == pytest.approx(v1, rel=0.05)
    capacity_ah = 5.0
    drained_ah_per_s = theil_sen([(t, c) for t, _, c in samples])
    drained_units_per_s = drained_ah_per_s / capacity_ah / battery_fraction_per_unit(PAPER)
    assert drained_units_per_s == pytest.approx(PAPER.uav.energy_cost[1] / PAPER.uav.slot_s, rel=0.1)

    await offboard.stop()
    await wait_for(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 5)
    await action.return_to_launch()
    await wait_for(tel.subscribe_flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH, 5)
    await wait_for(tel.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, 120 / SPEEDUP + 15)
    await wait_for(tel.subscribe_armed(), lambda armed: not armed, 30 / SPEEDUP + 5)
    pv = await tel.position_velocity_ned()
    assert math.hypot(pv.position.north_m, pv.position.east_m) < 1.0  # home, PX4's local origin
    assert math.hypot(mock.status()["north"] - station_n, mock.status()["east"] - station_e) < 1.0
    position = await tel.position()
    assert position.latitude_deg == pytest.approx(home.latitude_deg, abs=1e-5)
    assert position.longitude_deg == pytest.approx(home.longitude_deg, abs=1e-5)

    events = [e["event"] for e in mock.events()]
    assert events.count("armed") == 1 and "landed" in events and "disarmed" in events
    assert "offboard_lost" not in events  # MAVSDK's 20 Hz stream is enough at this speedup
    assert mock.running


@pytest.mark.mock(scenario="tiny", speedup=SPEEDUP)
async def test_mavsdk_setpoints_stopping_trigger_the_failsafe(mavsdk_mock: MavsdkSide) -> None:
    system, mock = mavsdk_mock.system, mavsdk_mock.mock
    tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
    await wait_for(tel.subscribe_health(), lambda h: h.is_armable, 10)
    await action.arm()
    await action.takeoff()
    await wait_for(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 30)
    await offboard.set_velocity_ned(VelocityNedYaw(0.0, 2.0, 0.0, 90.0))
    await offboard.start()
    await wait_for(tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD, 5)
    assert mock.status()["mode"] == "OFFBOARD"
    # The companion's link goes away: setpoints stop, the failsafe takes over.
    await mavsdk_mock.mavsdk.remove_connection(mavsdk_mock.connection)
    deadline = asyncio.get_running_loop().time() + 5.0
    while mock.status()["mode"] == "OFFBOARD":
        assert asyncio.get_running_loop().time() < deadline, "no failsafe"
        await asyncio.sleep(0.05)
    status = mock.status()
    assert status["mode"] == "POSCTL" and status["armed"]
    lost = mock.events("offboard_lost")
    assert len(lost) == 1 and lost[0]["age_s"] >= 1.0
