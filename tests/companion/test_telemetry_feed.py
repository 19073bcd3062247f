"""The one telemetry fan-out both links own (`TelemetryFeed`): snapshots folded in the scenario's frame,
every waiter woken on a change. The links themselves are flown against the mock in test_mavsdk_link.py
and test_pymavlink_link.py."""

from __future__ import annotations

import asyncio
import logging
import math

import pytest

from companion.vehicle.anchor import Frame, Home
from companion.vehicle.battery import BatterySource
from companion.vehicle.feed import TelemetryFeed, stop_tasks
from companion.vehicle.interface import FlightMode, VehicleError


def heard_position(feed: TelemetryFeed, time_s: float, north: float, east: float) -> None:
    feed.parts.time_s, feed.parts.position = time_s, (north, east, -10.0, 1.0, 0.0, 0.0)
    feed.publish()


async def test_a_snapshot_is_published_only_when_told_and_in_the_frame() -> None:
    feed = TelemetryFeed()
    assert feed.latest() is None and not feed.has_position()
    feed.parts.mode = FlightMode.HOLD
    feed.publish()  # a mode before any position: a snapshot, but no position yet
    first = feed.latest()
    assert first is not None and first.flight_mode is FlightMode.HOLD and not feed.has_position()
    heard_position(feed, 1.5, 30.0, 40.0)
    assert feed.has_position()
    feed.set_frame(Frame(10.0, 20.0))  # published again at once, in the new frame
    t = feed.latest()
    assert t is not None and (t.autopilot_time_s, t.north_m, t.east_m) == (1.5, 20.0, 20.0)
    assert feed.frame.to_local(20.0, 20.0) == (30.0, 40.0)


async def test_set_frame_before_any_snapshot_publishes_nothing() -> None:
    feed = TelemetryFeed()
    feed.set_frame(Frame(1.0, 1.0))
    assert feed.latest() is None


async def test_every_waiter_is_woken_by_one_publish() -> None:
    feed = TelemetryFeed()
    stream = feed.snapshots()
    next_snapshot = asyncio.ensure_future(anext(stream))
    waiter = asyncio.ensure_future(feed.wait_change())
    await asyncio.sleep(0)  # both are waiting now
    assert not next_snapshot.done() and not waiter.done()
    heard_position(feed, 2.0, 1.0, 2.0)
    snapshot = await asyncio.wait_for(next_snapshot, 1.0)
    await asyncio.wait_for(waiter, 1.0)
    assert snapshot is feed.latest() and math.isclose(snapshot.north_m, 1.0)
    await stream.aclose()


async def test_stop_tasks_ends_every_task_whatever_it_raises() -> None:
    async def forever() -> None:
        await asyncio.sleep(3600)

    async def failing() -> None:
        raise RuntimeError("broken")

    tasks = [asyncio.ensure_future(forever()), asyncio.ensure_future(failing())]
    await asyncio.sleep(0)
    await asyncio.wait_for(stop_tasks(tasks), 1.0)
    assert tasks == []


async def test_a_battery_reading_is_stamped_and_published_and_home_is_waited_for() -> None:
    feed = TelemetryFeed()
    source = BatterySource()
    source.capacity_mah = 5000.0
    feed.publish_battery(source.read(1.0, 80.0, 36.0), 12.5)
    t = feed.latest()
    assert t is not None and t.battery_fraction == 0.8 and t.battery_time_s == 12.5
    assert t.battery_resolution == 1.0 / 5000.0 and t.battery_drain_per_s == 36.0 / (5.0 * 3600.0)
    with pytest.raises(VehicleError, match=r"no HOME_POSITION within 0\.1 s"):
        await feed.wait_home(0.1)
    feed.home = Home(47.4, 8.5, 1.0, 2.0)
    assert await feed.wait_home(0.1) == Home(47.4, 8.5, 1.0, 2.0)


def test_the_batterys_source_is_said_once_and_again_when_it_changes(caplog: pytest.LogCaptureFixture) -> None:
    source = BatterySource()  # BAT1_CAPACITY unknown: the percent
    with caplog.at_level(logging.INFO, logger="companion.vehicle.battery"):
        for _ in range(3):
            assert source.read(1.0, 80.0, 36.0).source == "percent"
        source.capacity_mah = 5000.0
        assert source.read(1.0, 80.0, 36.0).source == "capacity"
        assert source.read(1.0, 60.0, 36.0).source == "percent"  # the count disagrees by 20 %
    assert [r.getMessage() for r in caplog.records] == [
        "battery read from battery_remaining (1 % steps)", "battery read from the mAh count",
        "the battery's mAh count against BAT1_CAPACITY 5000 disagrees with its percent by 20.0 %: "
        "reading the percent"]
