"""The mock's parts on hand-made numbers: modes, energy, setpoints, faults, station, nodes, motion."""

from __future__ import annotations

import math
import statistics
from itertools import pairwise
from types import SimpleNamespace

import pytest

from policies.world.route import battery_fraction_per_unit, energy_units
from policies.world.scenario import load
from sitl_mock.battery import Battery, units_per_slot
from sitl_mock.draws import CommonDraws
from sitl_mock.faults import FaultError, FaultSchedule, parse_request, parse_schedule_entry
from sitl_mock.iot import IoTNodes, Packet
from sitl_mock.kinematics import Limits, Motion, step
from sitl_mock.link import LinkAddress
from sitl_mock.px4_modes import FlightMode
from sitl_mock.setpoints import SetpointError, parse_local_ned
from sitl_mock.station import ChargingStation
from sitl_mock.telemetry import MAX_WALL_HZ, Streams

PAPER = load("paper")


def test_px4_mode_encoding() -> None:
    assert FlightMode.OFFBOARD.custom_mode == 6 << 16
    assert FlightMode.HOLD.custom_mode == 4 << 16 | 3 << 24
    assert FlightMode.RTL.custom_mode == 4 << 16 | 5 << 24
    for mode in FlightMode:
        assert FlightMode.from_custom_mode(mode.custom_mode) is mode
    assert FlightMode.from_main_sub(4, 4) is None  # MISSION: not in the mock
    assert FlightMode.from_main_sub(1, 0) is None  # MANUAL


def test_a_slot_at_each_level_costs_its_units() -> None:
    u = battery_fraction_per_unit(PAPER)
    for v, m in zip(PAPER.uav.speeds_mps, PAPER.uav.energy_cost, strict=True):
        assert units_per_slot(PAPER, v) == m
        battery = Battery(PAPER)
        for _ in range(100):
            battery.step(PAPER.uav.slot_s / 100, v, airborne=True)
        assert battery.fraction == pytest.approx(1.0 - m * u)
    # Between levels linear, hovering as the slowest level, beyond the fastest extrapolated.
    assert units_per_slot(PAPER, 7.5) == pytest.approx(2.5)
    assert units_per_slot(PAPER, 0.0) == units_per_slot(PAPER, 3.0) == 2
    assert units_per_slot(PAPER, 20.0) == pytest.approx(5.0)
    battery = Battery(PAPER)
    battery.step(10.0, 10.0, airborne=False)
    assert battery.fraction == 1.0  # nothing on the ground


def test_energy_units_follow_the_model() -> None:
    battery = Battery(PAPER)
    e = PAPER.E
    for k in range(1, 20):
        battery.step(PAPER.uav.slot_s, PAPER.uav.speeds_mps[2], airborne=True)
        assert energy_units(PAPER, battery.fraction) == e - k * PAPER.uav.energy_cost[2]
    assert 1.0 - battery.consumed_mah / battery.capacity_mah == pytest.approx(battery.fraction, abs=1e-4)


def _setpoint(**fields: float) -> SimpleNamespace:
    base = {"coordinate_frame": 1, "type_mask": 3527, "x": 0.0, "y": 0.0, "z": 0.0,
            "vx": 1.0, "vy": 2.0, "vz": -0.5, "yaw": 0.0}
    base.update(fields)
    return SimpleNamespace(**base)


def test_setpoints_checked_as_px4_would() -> None:
    sp = parse_local_ned(_setpoint(), vehicle_yaw=0.0)
    assert sp.velocity == (1.0, 2.0, -0.5) and sp.position is None and sp.yaw is None
    assert parse_local_ned(_setpoint(type_mask=2503, yaw=1.0), 0.0).yaw == 1.0
    body = parse_local_ned(_setpoint(coordinate_frame=8, vx=1.0, vy=0.0), vehicle_yaw=math.pi / 2)
    assert body.velocity == pytest.approx((0.0, 1.0, -0.5))
    pos = parse_local_ned(_setpoint(type_mask=0b110111111000, x=5.0, y=6.0, z=-7.0), 0.0)
    assert pos.position == (5.0, 6.0, -7.0) and pos.velocity is None
    for fields, message in [({"vx": math.nan}, "velocity x = nan is not finite"),
                            ({"vy": 1e5}, "absurd"),
                            ({"coordinate_frame": 6}, "coordinate_frame 6 unsupported"),
                            ({"type_mask": 3527 | 16}, "velocity must use all of vx, vy, vz"),
                            ({"type_mask": 0xFFF}, "neither position nor velocity"),
                            ({"type_mask": 2503, "yaw": math.inf}, "yaw inf is not finite")]:
        with pytest.raises(SetpointError, match=message):
            parse_local_ned(_setpoint(**fields), 0.0)


def test_fault_requests_parse_or_say_what_is_wrong() -> None:
    f = parse_schedule_entry("30:gps_glitch:north_m=12,duration_s=4")
    assert (f.kind, f.at_s) == ("gps_glitch", 30)
    assert (f.arg("north_m"), f.arg("east_m"), f.arg("duration_s")) == (12, 0, 4)
    assert parse_schedule_entry("5:iot_stop").arg("duration_s") == math.inf
    assert parse_request({"fault": "battery_jump", "by": -0.2}).args == {"by": -0.2}
    for text, message in [("link_drop", "expected AT:KIND"), ("3:flood", "unknown fault 'flood'"),
                          ("3:link_drop:speed=2", "takes no argument 'speed'"),
                          ("3:link_drop:duration_s", "is not NAME=VALUE"),
                          ("-1:link_drop", "non-negative"),
                          ("3:link_drop:duration_s=-2", "not a valid value")]:
        with pytest.raises(FaultError, match=message):
            parse_schedule_entry(text)
    with pytest.raises(FaultError, match="needs \"fault\""):
        parse_request({"kind": "link_drop"})


def test_a_fault_that_waits_for_a_state_falls_when_it_holds_and_its_time_has_come() -> None:
    waiting = parse_request({"fault": "link_drop", "when": "offboard_over_route", "duration_s": 2})
    assert (waiting.when, waiting.at_s, waiting.args) == ("offboard_over_route", None, {"duration_s": 2})
    later = parse_request({"fault": "iot_stop", "at": 10, "when": "offboard_over_route"})
    schedule = FaultSchedule([waiting, later])
    assert schedule.due(20.0, lambda when: False) == [] and len(schedule) == 2
    assert schedule.due(5.0, lambda when: when == "offboard_over_route") == [waiting]
    assert schedule.due(20.0, lambda when: True) == [later] and len(schedule) == 0
    for request, message in [({"fault": "link_drop", "when": "landing"}, "unknown condition when='landing'"),
                             ({"fault": "link_drop", "when": 3}, "\"when\" must be one of")]:
        with pytest.raises(FaultError, match=message):
            parse_request(request)


def test_link_urls() -> None:
    assert LinkAddress.parse("udpout://127.0.0.1:14540") == LinkAddress(False, "127.0.0.1", 14540)
    assert LinkAddress.parse("udpout:127.0.0.1:14540") == LinkAddress(False, "127.0.0.1", 14540)
    assert LinkAddress.parse("udpin://0.0.0.0:14550") == LinkAddress(True, "0.0.0.0", 14550)
    for bad in ("tcp://1.2.3.4:5", "udpout://nohost", "udpout://h:port"):
        with pytest.raises(ValueError, match="expected udpout://HOST:PORT"):
            LinkAddress.parse(bad)


def test_charging_time_is_geometric_with_mean_z() -> None:
    station = ChargingStation(PAPER, CommonDraws(3))
    draws = [station.draw_slots(swap) for swap in range(40_000)]
    z = PAPER.charging.mean_slots
    assert min(draws) == 1
    assert sum(draws) / len(draws) == pytest.approx(z, rel=4 * math.sqrt(z * (z - 1) / len(draws)) / z)
    assert sum(d == 1 for d in draws) / len(draws) == pytest.approx(1 / z, abs=0.01)


def test_station_swaps_once_per_visit() -> None:
    station = ChargingStation(PAPER, CommonDraws(1))
    n, e = PAPER.flight.station_ned
    assert station.step(0.0, n, e, landed=True, armed=False, full=True) is None  # full: nothing to do
    results = [station.step(t * 0.5, n, e, landed=True, armed=False, full=False) for t in range(400)]
    swaps = [r for r in results if r is not None]
    assert len(swaps) == 1 and station.swaps == 1
    assert swaps[0] == station.draw_slots(0)
    assert station.step(300.0, n + 5, e, landed=True, armed=False, full=False) is None  # off the pad


def dock_until_swapped(station: ChargingStation, t: float) -> tuple[int, float]:
    """Dock at time t until the swap; (slots it took, the time after leaving the pad)."""
    n, e = PAPER.flight.station_ned
    while (slots := station.step(t, n, e, landed=True, armed=False, full=False)) is None:
        t += 0.25
    station.step(t + 0.25, n, e, landed=True, armed=True, full=True)  # armed: off the charger
    return slots, t + 0.5


def test_the_nth_swap_takes_the_same_time_whenever_it_comes() -> None:
    """Swap times are keyed by the swap's number: another flight (docking at other times, after a
    cancelled docking, on another pad) sees the n-th swap take the same slots."""
    early, late = ChargingStation(PAPER, CommonDraws(11)), ChargingStation(PAPER, CommonDraws(11))
    n, e = PAPER.flight.station_ned
    t_early, t_late = 0.0, 37.3
    took_early, took_late = [], []
    for swap in range(12):
        slots, t_early = dock_until_swapped(early, t_early + 5.0)
        took_early.append(slots)
        # The late flight first docks and leaves before its swap: that docking draws afresh, and the
        # swap it then waits for is the same one as the early flight's.
        late.step(t_late, n, e, landed=True, armed=False, full=False)
        late.step(t_late + 0.25, n, e, landed=True, armed=True, full=False)
        slots, t_late = dock_until_swapped(late, t_late + 13.0 + 7.1 * swap)
        took_late.append(slots)
    assert took_late == [late.draw_slots(swap, docking=1) for swap in range(12)]
    assert took_early == [early.draw_slots(swap) for swap in range(12)]
    assert len(set(took_early)) > 3  # not a constant
    other_seed = ChargingStation(PAPER, CommonDraws(12))
    assert [other_seed.draw_slots(swap) for swap in range(12)] != took_early


def test_nodes_send_at_rate_and_number_their_packets() -> None:
    nodes = IoTNodes(PAPER, CommonDraws(9))
    draws = [nodes.send(2, slot, float(slot)) for slot in range(2000)]
    k, p = PAPER.iot.nodes_per_cell[2], PAPER.iot.p[2]
    total = sum(len(d) for d in draws)
    assert abs(total - 2000 * k * p) <= 4 * math.sqrt(2000 * k * p * (1 - p))
    assert [pk.seq for d in draws for pk in d if pk.node_index == 0] == list(range(
        sum(pk.node_index == 0 for d in draws for pk in d)))
    # Independent across slots: node 0's sends in consecutive slots are uncorrelated.
    sends = [any(pk.node_index == 0 for pk in d) for d in draws]
    both = sum(a and b for a, b in pairwise(sends)) / (len(sends) - 1)
    assert both == pytest.approx(p * p, abs=4 * math.sqrt(p * p * (1 - p * p) / len(sends)))


def sent_nodes(packets: list[Packet]) -> set[int]:
    return {pk.node_index for pk in packets}


def test_packets_are_common_random_numbers_per_battery_and_slot() -> None:
    """Two flights with one seed: the k-th slot over the route on battery n draws the same
    uniforms, however many slots each flew on earlier batteries and wherever it was."""
    a, b = IoTNodes(PAPER, CommonDraws(4)), IoTNodes(PAPER, CommonDraws(4))
    for slot in range(7):  # battery 0: a flies 7 slots over cell 0, b 23 over cell 3
        a.send(0, slot, float(slot), battery=0)
    for slot in range(23):
        b.send(3, slot, float(slot), battery=0)
    on_a = [a.send(2, 100 + k, 0.0, battery=1) for k in range(40)]
    on_b = [b.send(2, 300 + k, 0.0, battery=1) for k in range(40)]
    assert [sent_nodes(x) for x in on_a] == [sent_nodes(x) for x in on_b]
    # In another cell at the same (n, k), the same uniforms: a sparser cell sends from a subset.
    c = IoTNodes(PAPER, CommonDraws(4))
    on_c = [c.send(0, k, 0.0, battery=1) for k in range(40)]
    assert all(sent_nodes(x) <= sent_nodes(y) for x, y in zip(on_c, on_a, strict=True))
    assert sum(map(len, on_c)) < sum(map(len, on_a))
    # Another seed draws otherwise.
    d = IoTNodes(PAPER, CommonDraws(5))
    assert [sent_nodes(d.send(2, k, 0.0, battery=1)) for k in range(40)] != [sent_nodes(x) for x in on_a]


def test_common_draws_are_uniform_and_keyed() -> None:
    draws = CommonDraws(0)
    us = [draws.uniform("x", i) for i in range(20_000)]
    assert all(0.0 <= u < 1.0 for u in us)
    assert statistics.fmean(us) == pytest.approx(0.5, abs=4 * math.sqrt(1 / 12 / len(us)))
    assert sum(u < 0.1 for u in us) / len(us) == pytest.approx(0.1, abs=0.01)
    assert draws.uniform("x", 3) == CommonDraws(0).uniform("x", 3)
    assert len({draws.uniform("x", 3), draws.uniform("y", 3), draws.uniform("x", 3, 0),
                CommonDraws(1).uniform("x", 3)}) == 4


def test_motion_respects_acceleration_and_speed_limits() -> None:
    limits = Limits(horizontal_mps=12.0, up_mps=3.0, down_mps=1.5, accel_horizontal_mps2=5.0)
    m = Motion(0.0, 0.0, -10.0)
    step(m, 1.0, (20.0, 0.0, 0.0), limits, None, motors_on=True)
    assert m.vn <= 5.0 + 1e-9  # at most a·t after 1 s
    step(m, 10.0, (20.0, 0.0, 0.0), limits, None, motors_on=True)
    assert m.vn == pytest.approx(12.0)  # clipped to the limit
    step(m, 10.0, (0.0, 0.0, 5.0), limits, None, motors_on=True)
    assert m.down == 0.0 and m.on_ground and m.vn == 0.0  # descended to the ground and stopped


def test_stream_rates_follow_world_time_with_wall_caps() -> None:
    fast, slow = Streams(speedup=20.0), Streams(speedup=0.25)
    heartbeat, position = 0, 32
    assert fast.wall_period(heartbeat) == pytest.approx(1 / 20)
    assert fast.wall_period(position) == pytest.approx(1 / MAX_WALL_HZ)
    assert slow.wall_period(heartbeat) == 1.0  # never less than 1 Hz of wall time
    slow.set_interval(position, -1)
    assert math.isinf(slow.wall_period(position))
    slow.set_interval(position, 0)
    assert slow.wall_period(position) == pytest.approx(1 / (20 * 0.25))


def test_the_motors_spool_up_for_com_spoolup_time_after_arming_before_any_climb() -> None:
    """PX4's mc_pos_control Takeoff (spoolup → ready_for_takeoff, COM_SPOOLUP_TIME 1 s): a takeoff
    asked for at once after arming starts climbing only a spool-up after the arm."""
    from sitl_mock.flight import FlightController
    from sitl_mock.params import px4_parameters

    def takeoff_detected_at(spoolup_s: float) -> float:
        params = px4_parameters(5000.0, 12.0)
        params.set("COM_SPOOLUP_TIME", spoolup_s)
        clock = [0.0]
        detected: list[float] = []

        def on_event(kind: str, text: str, fields: object) -> None:
            if kind == "takeoff_detected":
                detected.append(clock[0])

        controller = FlightController(Motion(0.0, 0.0, 0.0), Battery(PAPER), params, (0.0, 0.0, 0.0),
                                      on_event)
        controller.arm(0.0)
        controller.takeoff(0.0, 5.0)
        while clock[0] < 2.0 and not detected:
            clock[0] = round(clock[0] + 0.02, 6)
            controller.step(clock[0], 0.02)
            assert clock[0] >= spoolup_s or controller.motion.on_ground
        return detected[0]

    # Off the skids a few centimetres up: 0.16 s into the climb.
    without = takeoff_detected_at(0.0)
    assert without <= 0.3
    assert takeoff_detected_at(1.0) == pytest.approx(1.0 + without, abs=0.05)
