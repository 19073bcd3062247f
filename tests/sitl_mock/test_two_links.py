"""A companion (MAVSDK) and a ground station (pymavlink) on two links of one mock, as in the field."""

from __future__ import annotations

import asyncio
import itertools
import math
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from mock_autopilot import MockAutopilot
from mock_clients import GroundStation, destroy_mavsdk, wait_flight_mode
from pymavlink import mavutil

from companion.ports import free_port
from policies.world.route import RouteGeometry, battery_fraction_per_unit
from policies.world.scenario import load

pytestmark = pytest.mark.slow  # real processes and a flight: seconds each
M = mavutil.mavlink
TINY = load("tiny")
SPEEDUP = 4.0


async def test_ground_station_takes_over_from_the_companion(
        mock_autopilot_factory, ground_station: GroundStation) -> None:  # type: ignore[no-untyped-def]
    gcs_port = ground_station.conn.port.getsockname()[1]
    companion_port = free_port()
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mavsdk.add_any_connection(f"udpin://0.0.0.0:{companion_port}")
        mock: MockAutopilot = mock_autopilot_factory(
            connect=[f"udpout://127.0.0.1:{companion_port}", f"udpout://127.0.0.1:{gcs_port}"],
            scenario="tiny", speedup=SPEEDUP, extra=["--start", "route", "--local-origin", "scenario"])
        system = await mavsdk.first_autopilot(15.0)
        assert system is not None
        tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        await asyncio.to_thread(ground_station.wait, "HEARTBEAT")
        async for pv in tel.subscribe_position_velocity_ned():
            if math.isfinite(pv.position.north_m):
                break
        # Booted with --start route: on the ground at the first corner.
        assert (pv.position.north_m, pv.position.east_m) == pytest.approx(TINY.flight.route_ned[0])

        await action.arm()
        await action.takeoff()
        await wait_flight_mode(tel, FlightMode.HOLD, 30)
        # Fly to a route corner with a position setpoint; the ground truth sees it on the route.
        target = TINY.flight.route_ned[1]
        await offboard.set_position_ned(PositionNedYaw(target[0], target[1], -TINY.flight.altitude_m, 0.0))
        await offboard.start()
        async for pv in tel.subscribe_position_velocity_ned():
            if math.dist((pv.position.north_m, pv.position.east_m), target) < 0.2:
                break
        # The first slot record after the arrival (the one before may be a second of world time
        # short of the corner, by how the slots fell on the flight).
        arrived_s = mock.status()["t"]
        for _ in range(100):  # 5 s of wall time
            if slots := [r for r in mock.truth("slot") if r["t"] >= arrived_s]:
                break
            await asyncio.sleep(0.05)
        assert slots, "no slot record after the arrival"
        slot = slots[0]
        along = RouteGeometry.of(TINY).project(*target).along_m
        assert slot["over_route"] and slot["along_m"] == pytest.approx(along, abs=1.0)

        # The ground station switches to POSCTL: the companion's MAVSDK sees it, offboard is over.
        assert await asyncio.to_thread(ground_station.set_mode, 3) == M.MAV_RESULT_ACCEPTED
        await wait_flight_mode(tel, FlightMode.POSCTL, 5)
        # MAVSDK still streams setpoints for a while; they never switch the vehicle back.
        await asyncio.sleep(1.5)
        assert await tel.flight_mode() == FlightMode.POSCTL
        changes = mock.events("mode")
        assert changes[-1]["from"] == "OFFBOARD" and changes[-1]["to"] == "POSCTL"
        assert not mock.events("offboard_lost")
    finally:
        await destroy_mavsdk(mavsdk)
    # A slot hovering in the air costs m_0 units, as stated (the ground truth says so too).
    u = battery_fraction_per_unit(TINY)

    def hovering(r: dict[str, Any]) -> bool:
        in_air = r["landed_state"] == "IN_AIR" and r["battery"] > 0
        return in_air and r["speed_mps"] < 0.5 and abs(r["vd"]) < 0.1

    hovered = [(a, b) for a, b in itertools.pairwise(mock.truth("slot")) if hovering(a) and hovering(b)]
    assert hovered
    for a, b in hovered:
        assert a["battery"] - b["battery"] == pytest.approx(TINY.uav.energy_cost[0] * u, rel=1e-3)
