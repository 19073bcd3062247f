"""The companion against the mock with PX4's behaviours switched on, and against what PX4 really does
to it: its mode after disarming, its local frame, BAT1_CAPACITY −1, a force-disarm, a signal during
LAND, a monitor that claims a full battery, a rogue system, a refused OFFBOARD, offboard loss without RC.
"""

from __future__ import annotations

import os
import socket
import struct
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeAlias

import pytest
from companion_process import CompanionProcess, wait_until
from mock_autopilot import MockAutopilot

from companion.ports import free_port
from policies.world.route import battery_fraction_per_unit
from policies.world.scenario import load

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

pytestmark = pytest.mark.e2e

SPEEDUP = 5.0
TINY = load("tiny")
PX4 = ["--mode-after-disarm", "px4", "--local-origin", "boot", "--rc", "absent", "--bat1-capacity", "-1"]
"""The mock as a PX4 SITL out of the box would be (docs/sitl_mock.md)."""
M = mavutil.mavlink


def start_mock(factory: Callable[..., MockAutopilot], links: list[int], *, speedup: float = SPEEDUP,
               seed: int = 1, extra: list[str] | None = None,
               faults: list[str] | None = None) -> MockAutopilot:
    return factory(connect=[f"udpout://127.0.0.1:{p}" for p in links], scenario="tiny", speedup=speedup,
                   seed=seed, extra=PX4 + (extra or []), faults=faults)


Flight: TypeAlias = Callable[..., tuple[CompanionProcess, MockAutopilot]]


@pytest.fixture
def fly(mock_autopilot_factory: Callable[..., MockAutopilot],
        companion_factory: Callable[..., CompanionProcess], tiny_policy: Path) -> Flight:
    """`fly(args, also=(ports,), **mock)`: a companion flying `tiny_policy` (`args` added to its command
    line) on a free port, then the PX4-like mock (`start_mock(**mock)`) sending to it and to the ports
    in `also` (other ground stations)."""
    def start(args: list[str] | None = None, *, also: tuple[int, ...] = (),
              **mock: Any) -> tuple[CompanionProcess, MockAutopilot]:
        port = free_port()
        companion = companion_factory(port, tiny_policy, extra=args)
        return companion, start_mock(mock_autopilot_factory, [port, *also], **mock)

    return start


def command_modes(mock: MockAutopilot, after_t: float) -> list[str]:
    return [e["to"] for e in mock.events("mode") if e["t"] > after_t and e["source"] == "command"]


class GroundStation:
    """A second pymavlink ground station on the mock's second link (it may command the vehicle too)."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254,
                                               source_component=190, dialect="common")

    def heard(self) -> bool:
        return self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2) is not None

    def force_disarm(self) -> None:
        self.conn.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def ground_station() -> Iterator[tuple[int, GroundStation]]:
    port = free_port()
    gcs = GroundStation(port)
    yield port, gcs
    gcs.close()


def test_two_battery_cycles_with_px4s_mode_after_disarm_frame_and_battery(fly: Flight) -> None:
    companion, mock = fly(["--charges", "2"], seed=3)
    assert companion.wait(timeout=60) == 0, companion.stderr()[-3000:]
    assert companion.summary()["outcome"] == "done"
    assert len(mock.events("battery_swapped")) == 2
    # PX4 went back to OFFBOARD after each landing; the companion took off again from there.
    back = [e for e in mock.events("mode")
            if (e["from"], e["to"], e["source"]) == ("LAND", "OFFBOARD", "disarmed")]
    assert len(back) == 2
    # The route was flown where the scenario puts it, though the autopilot reported metres from home.
    slots = [r for r in mock.truth("slot") if r["mode"] == "OFFBOARD" and r["over_route"]]
    assert len(slots) >= 6
    landings = mock.events("landed")
    station = TINY.flight.station_ned
    assert len(landings) == 2
    assert all(abs(e["north"] - station[0]) < 1.5 and abs(e["east"] - station[1]) < 1.5 for e in landings)
    assert "battery read from battery_remaining" in companion.stderr()  # BAT1_CAPACITY -1


def test_home_away_from_the_station_is_refused_before_arming(fly: Flight) -> None:
    companion, mock = fly(extra=["--start", "route"])
    assert companion.wait(timeout=30) == 3
    assert "refusing to fly" in companion.stderr() and "from the station" in companion.stderr()
    assert mock.events("armed") == []


def test_a_force_disarm_from_another_ground_station_stops_the_companion(
    fly: Flight, ground_station: tuple[int, GroundStation],
) -> None:
    gcs_port, gcs = ground_station
    companion, mock = fly(also=(gcs_port,), seed=5)
    wait_until(gcs.heard, timeout=10, what="the mock's heartbeat at the ground station")
    wait_until(mock.flying_offboard_over_route, timeout=30, what="the vehicle flying OFFBOARD over the route")
    gcs.force_disarm()
    wait_until(lambda: bool(mock.events("disarmed")), timeout=5, what="the force-disarm")
    disarmed_t = mock.events("disarmed")[0]["t"]
    assert companion.wait(timeout=10) == 4
    assert companion.summary()["outcome"] == "disarmed"
    assert "vehicle disarmed while the companion flew it" in companion.stderr()
    # It stopped streaming and deciding slots, and commanded nothing after.
    def after() -> list[int]:
        return [r["setpoints_received"] for r in mock.truth("slot") if r["t"] > disarmed_t + 1.0]

    wait_until(lambda: len(after()) >= 2, timeout=10, what="two of the mock's slots after the disarm")
    assert len(set(after())) == 1
    assert [r for r in companion.route_slots() if r["autopilot_time_s"] > disarmed_t + 1.0] == []
    assert command_modes(mock, disarmed_t) == []


def test_sigterm_during_the_autopilots_land_leaves_it_landing(fly: Flight) -> None:
    companion, mock = fly(speedup=2.0, seed=2)

    def landing_in_the_air() -> bool:
        s = mock.status()
        return s["mode"] == "LAND" and s["armed"] and s["down"] < -0.3

    wait_until(landing_in_the_air, timeout=60, what="the companion's landing at the station")
    signalled_t = mock.status()["t"]
    companion.terminate()
    assert companion.wait(timeout=10) == 0
    wait_until(lambda: not mock.status()["armed"], timeout=30, what="the landing to end")
    assert command_modes(mock, signalled_t) == []  # no HOLD: the vehicle was never left hovering
    assert mock.events("landed")


def test_a_battery_claiming_full_in_flight_is_not_believed(fly: Flight) -> None:
    companion, mock = fly(["--charges", "1"], seed=6)
    wait_until(lambda: len(companion.route_slots()) >= 2, timeout=30, what="two slots on the route")
    # While it flies the route in OFFBOARD (the mock waits for that itself, however late the test is).
    assert mock.control({"fault": "battery_misreport", "when": "offboard_over_route", "to": 1.0,
                         "duration_s": 6.0})["ok"]
    assert companion.wait(timeout=60) == 0, companion.stderr()[-3000:]
    depleted = [r for r in companion.slots() if r["kind"] == "depleted"]
    assert depleted
    # It left the route on its own count of the energy, not when the lie ended: the true charge then
    # was the reserve, give or take a unit (old behaviour: the battery was empty).
    truth = {r["slot"]: r for r in mock.truth("slot")}
    at_depletion = truth[depleted[0]["slot"]]["battery"]
    unit = battery_fraction_per_unit(TINY)
    assert at_depletion >= TINY.flight.battery_reserve - 1.5 * unit, at_depletion
    assert "battery_implausible" in {f for r in companion.slots() for f in r.get("faults", [])}


def test_a_rogue_system_heartbeating_first_does_not_take_the_link(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    tiny_policy: Path,
) -> None:
    port = free_port()
    stop = threading.Event()
    rogue = mavutil.mavlink.MAVLink(None, srcSystem=42, srcComponent=1)

    def heartbeat() -> None:  # a PX4-looking autopilot with system id 42, heard before the real one
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while not stop.is_set():
                packet = rogue.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 1,
                                                3 << 16 | 3 << 24, M.MAV_STATE_STANDBY).pack(rogue)
                s.sendto(packet, ("127.0.0.1", port))
                stop.wait(0.2)

    sender = threading.Thread(target=heartbeat, daemon=True)
    sender.start()
    try:
        companion = companion_factory(port, tiny_policy, extra=["--system-id", "1", "--slots", "2"])
        wait_until(lambda: "ignoring system 42" in companion.stderr(), timeout=20, what="the rogue noticed")
        mock = start_mock(mock_autopilot_factory, [port])
        assert companion.wait(timeout=40) == 0, companion.stderr()[-3000:]
        assert len(companion.route_slots()) == 2
        assert mock.events("armed")
    finally:
        stop.set()
        sender.join()


def test_offboard_after_a_second_of_setpoints_and_a_refused_switch_asked_again(fly: Flight) -> None:
    # In real time: each refused request is a MAVLink round trip of wall time, hovering on tiny's
    # battery. Tiny's 12 units leave 6-7 at the first slot after the spool-up, the second of
    # streaming and two refusals: one route slot is what they always afford (two needed 7, and a
    # loaded machine's round trips sometimes left 6); one shows the flight went on in OFFBOARD.
    companion, mock = fly(["--slots", "1"], faults=["0:refuse_offboard:times=2"], speedup=1.0)
    assert companion.wait(timeout=40) == 0, companion.stderr()[-3000:]
    refused = [e for e in mock.events("command_refused") if "OFFBOARD" in e["text"]]
    assert len(refused) == 2
    into = [e for e in mock.events("mode") if e["to"] == "OFFBOARD"]
    assert into and into[0]["stream_s"] >= 0.9  # a second of the autopilot's time, streamed first
    assert len(companion.route_slots()) == 1
    assert companion.summary()["outcome"] == "done"


def test_offboard_loss_without_rc_is_the_autopilots_return_and_the_companion_lets_it(fly: Flight) -> None:
    # PX4's own 1 s COM_OF_LOSS_T (world time), so that the 2 s link drop below trips the failsafe.
    companion, mock = fly(seed=8, extra=["--param", "COM_OF_LOSS_T=1"])
    # Flying the route in OFFBOARD (the mock waits for that itself); 2 s > COM_OF_LOSS_T: the failsafe.
    assert mock.control({"fault": "link_drop", "when": "offboard_over_route", "duration_s": 2.0})["ok"]
    assert companion.wait(timeout=20) == 3  # the link was lost (not a takeover): telemetry_lost
    assert companion.summary()["outcome"] == "telemetry_lost"
    lost = mock.events("offboard_lost")
    assert lost and lost[0]["action"] == "return"  # COM_OBL_RC_ACT 0 without RC: NAV_RCL_ACT Return
    wait_until(lambda: not mock.status()["armed"], timeout=60, what="the autopilot's return and landing")
    assert command_modes(mock, lost[0]["t"]) == []


def test_px4s_battery_failsafe_is_let_be(fly: Flight, ground_station: tuple[int, GroundStation]) -> None:
    """COM_LOW_BAT_ACT 3: at BAT_CRIT_THR PX4 returns, at BAT_EMERGEN_THR it lands; the companion lets go."""
    gcs_port, gcs = ground_station
    companion, mock = fly(also=(gcs_port,), seed=12)
    wait_until(gcs.heard, timeout=10, what="the mock's heartbeat at the ground station")
    gcs.conn.mav.param_set_send(1, 1, b"COM_LOW_BAT_ACT", struct.unpack("<f", struct.pack("<i", 3))[0],
                                M.MAV_PARAM_TYPE_INT32)
    wait_until(lambda: bool(mock.events("param_set")), timeout=10, what="COM_LOW_BAT_ACT set")
    # Below BAT_CRIT_THR 7 %, while the companion flies the route in OFFBOARD (the mock waits for it).
    assert mock.control({"fault": "battery_jump", "when": "offboard_over_route", "to": 0.065})["ok"]
    assert companion.wait(timeout=15) == 4
    jump_t = next(e["t"] for e in mock.events("fault") if e["fault"] == "battery_jump")
    failsafes = [e["to"] for e in mock.events("mode") if e["t"] >= jump_t and e["source"] == "failsafe"]
    assert failsafes and failsafes[0] in ("RTL", "LAND")
    wait_until(lambda: not mock.status()["armed"], timeout=60, what="the autopilot's landing")
    assert command_modes(mock, jump_t) == []
