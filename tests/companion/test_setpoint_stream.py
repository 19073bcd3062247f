"""The setpoint stream: its rate in autopilot time, its figures, silence once the vehicle is not ours,
and silence on stale telemetry until the vehicle's mode after the gap is judged.

The vehicle here only records what it is sent (the stream's own job is the timing); flying against
a real autopilot is tests/e2e.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator
from dataclasses import replace

from builders import telemetry

from companion.flight.safety import LINK_LOST_S, LINK_RECOVERY_S, Authority, LinkGaps
from companion.flight.setpoint_stream import SetpointStream
from companion.vehicle.clock import AutopilotClock
from companion.vehicle.interface import FlightMode, Setpoint, Telemetry


class RecordingVehicle:
    """Telemetry always fresh (a new snapshot each time it is asked for), unless `silent`."""

    def __init__(self) -> None:
        self.sent: list[float] = []
        self.stops: list[float] = []
        self.silent = False
        self.snapshot = telemetry(battery_resolution=2e-4, received_wall_s=time.monotonic())

    async def set_velocity_ned(self, setpoint: Setpoint) -> None:
        self.sent.append(time.monotonic())

    def stop_setpoints(self) -> None:
        self.stops.append(time.monotonic())

    def latest(self) -> Telemetry:
        if not self.silent:
            self.snapshot = replace(self.snapshot, received_wall_s=time.monotonic())
        return self.snapshot

    def telemetry(self) -> AsyncIterator[Telemetry]:  # not used by the stream
        raise NotImplementedError


class Still:
    """A steering that always says the same, or nothing (`setpoint = None`)."""

    def __init__(self, setpoint: Setpoint | None) -> None:
        self.fixed = setpoint

    def setpoint(self, t: Telemetry) -> Setpoint | None:
        return self.fixed


async def test_streams_at_25_hz_of_autopilot_time_and_stops_when_released() -> None:
    vehicle = RecordingVehicle()
    clock = AutopilotClock(speedup=4.0)  # the autopilot runs 4× the wall clock: 100 Hz of wall time
    clock.observe(0.0, time.monotonic())
    authority = Authority()
    stream = SetpointStream(vehicle, clock, authority, Still(Setpoint(1.0, 0.0, 0.0, 0.0)))  # type: ignore[arg-type]
    stream.start()
    await asyncio.sleep(1.0)
    figures = stream.figures()
    assert 85 <= figures.wall_hz <= 105
    assert 21 <= figures.autopilot_hz <= 26
    # What the gaps must respect is PX4's offboard watchdog, COM_OF_LOSS_T = 1 s of autopilot
    # time (250 ms of wall time at speedup 4); half of it is the margin. A bound of a few periods
    # (10 ms each) would measure the machine's scheduler, not the stream: on a loaded 2-core
    # machine one wake-up comes 60 ms late now and then.
    assert figures.max_gap_ms < 0.5 * 1000.0 / clock.speedup
    assert figures.setpoints == len(vehicle.sent)
    # Someone else has the vehicle: not one more setpoint.
    authority.expect({FlightMode.OFFBOARD})
    authority.observe(FlightMode.POSCTL)
    await asyncio.sleep(0.02)
    count = len(vehicle.sent)
    await asyncio.sleep(0.3)
    assert len(vehicle.sent) == count
    await stream.stop()


async def test_a_pause_chosen_by_the_flight_is_not_a_gap() -> None:
    vehicle = RecordingVehicle()
    clock = AutopilotClock(speedup=1.0)
    clock.observe(0.0, time.monotonic())
    steering = Still(Setpoint(0.0, 0.0, 0.0, 0.0))
    stream = SetpointStream(vehicle, clock, Authority(), steering)  # type: ignore[arg-type]
    stream.start()
    await asyncio.sleep(0.3)
    steering.fixed = None  # landed: nothing to stream
    await asyncio.sleep(0.5)
    steering.fixed = Setpoint(0.0, 0.0, 0.0, 0.0)
    await asyncio.sleep(0.3)
    await stream.stop()
    # The 500 ms pause, counted as a gap, would show as one of at least 500 ms; streaming at 25 Hz
    # (40 ms), a gap under half the pause is a late wake-up on a loaded machine, not the pause.
    assert stream.figures().max_gap_ms < 250


class StallingVehicle(RecordingVehicle):
    """Sends as asked, but the third send takes 150 ms (a loop that stalled)."""

    async def set_velocity_ned(self, setpoint: Setpoint) -> None:
        if len(self.sent) == 2:
            time.sleep(0.15)  # noqa: ASYNC251  (blocks the event loop on purpose: a stall)
        await super().set_velocity_ned(setpoint)


async def judge_modes(vehicle: RecordingVehicle, authority: Authority, speedup: float,
                      mode: list[FlightMode] | None = None) -> None:
    """What `Manoeuvres.watch_modes` does with each snapshot: judge its mode (`mode[0]`, OFFBOARD by
    default), after a gap through `LinkGaps`."""
    gaps = LinkGaps()
    shown = mode or [FlightMode.OFFBOARD]
    while True:
        t = vehicle.latest() if not vehicle.silent else None
        if t is not None:
            after = gaps.seen(t.received_wall_s, speedup)
            authority.observe(shown[0], after_link_gap_s=after, received_wall_s=t.received_wall_s)
        await asyncio.sleep(0.005)


async def test_each_long_gap_is_kept_with_its_autopilot_time() -> None:
    vehicle = StallingVehicle()
    clock = AutopilotClock(speedup=10.0)
    clock.observe(50.0, time.monotonic())
    authority = Authority()
    authority.expect({FlightMode.OFFBOARD})
    # The stall silences the telemetry too (1.5 s of the autopilot's): the stream goes on once the
    # mode after it is judged the companion's.
    judge = asyncio.create_task(judge_modes(vehicle, authority, clock.speedup))
    stream = SetpointStream(vehicle, clock, authority, Still(Setpoint(1.0, 0.0, 0.0, 0.0)))  # type: ignore[arg-type]
    stream.start()
    deadline = time.monotonic() + 30.0
    while len(vehicle.sent) < 6:
        assert time.monotonic() < deadline, "the stream did not go on after the stall"
        await asyncio.sleep(0.01)
    await stream.stop()
    judge.cancel()
    figures = stream.figures()
    stalls = [g for g in figures.long_gaps if g.gap_ms >= 150.0]
    assert len(stalls) == 1 and figures.gaps_over_100ms >= 1
    assert vehicle.sent[2] <= stalls[0].ended_wall_s < vehicle.sent[3]  # ended by the stalled send
    assert stalls[0].ended_autopilot_s >= 50.0 + 1.5  # 150 ms of wall time is 1.5 s of the autopilot's
    assert all(g.gap_ms > 50.0 for g in figures.long_gaps)


async def wait_for(condition: object, what: str, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():  # type: ignore[operator]
        assert time.monotonic() < deadline, f"no {what} within {timeout_s} s"
        await asyncio.sleep(0.005)


def streaming_in_offboard(speedup: float) -> tuple[RecordingVehicle, Authority, SetpointStream]:
    """A stream started on a recording vehicle the companion flies in OFFBOARD, at `speedup`."""
    vehicle = RecordingVehicle()
    clock = AutopilotClock(speedup=speedup)
    clock.observe(0.0, time.monotonic())
    authority = Authority()
    authority.expect({FlightMode.OFFBOARD})
    stream = SetpointStream(vehicle, clock, authority, Still(Setpoint(1.0, 0.0, 0.0, 0.0)))  # type: ignore[arg-type]
    stream.start()
    return vehicle, authority, stream


async def test_stale_telemetry_sends_nothing_and_after_the_gap_nothing_until_the_mode_is_judged() -> None:
    """A lost link: not one setpoint on the old telemetry (nor the link's re-send of the last one), and
    once telemetry is back, none before a snapshot past the link's recovery is judged the companion's:
    the first ones after a gap may still show the mode from before it (PX4 tells its mode at 1 Hz)."""
    vehicle, authority, stream = streaming_in_offboard(speedup := 5.0)
    judge = asyncio.create_task(judge_modes(vehicle, authority, speedup))
    await wait_for(lambda: len(vehicle.sent) >= 10, "setpoints")
    vehicle.silent = True  # the link drops
    silent_from = vehicle.snapshot.received_wall_s
    await wait_for(lambda: vehicle.stops, "stop_setpoints")
    await asyncio.sleep(3 * LINK_LOST_S / speedup)
    stale = [t for t in vehicle.sent if (t - silent_from) * speedup >= LINK_LOST_S]
    assert stale == []  # nothing once the telemetry was LINK_LOST_S old
    assert (vehicle.stops[0] - silent_from) * speedup >= LINK_LOST_S
    vehicle.silent = False  # the link is back
    back = time.monotonic()
    await wait_for(lambda: any(t > back for t in vehicle.sent), "setpoints after the gap")
    first = min(t for t in vehicle.sent if t > back)
    # Not before the link's recovery was over (the mode judged the companion's past it).
    assert (first - back) * speedup >= LINK_RECOVERY_S
    judge.cancel()
    await stream.stop()


async def test_after_a_gap_the_failsafes_mode_means_no_setpoint_ever() -> None:
    vehicle, authority, stream = streaming_in_offboard(speedup := 5.0)
    shown = [FlightMode.OFFBOARD]
    judge = asyncio.create_task(judge_modes(vehicle, authority, speedup, shown))
    await wait_for(lambda: len(vehicle.sent) >= 10, "setpoints")
    vehicle.silent = True
    await wait_for(lambda: vehicle.stops, "stop_setpoints")
    # The link is back; the first snapshots still show OFFBOARD (the HEARTBEAT has not come yet), then
    # the failsafe's POSCTL: the companion lets go.
    count = len(vehicle.sent)
    vehicle.silent = False
    await asyncio.sleep(0.5 * LINK_RECOVERY_S / speedup)
    shown[0] = FlightMode.POSCTL
    await wait_for(lambda: authority.released, "the takeover")
    assert authority.takeover is not None and authority.takeover.kind == "link_lost"
    await asyncio.sleep(3 * LINK_RECOVERY_S / speedup)
    assert len(vehicle.sent) == count
    judge.cancel()
    await stream.stop()
