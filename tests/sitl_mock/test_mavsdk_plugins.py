"""MAVSDK's plugins a new user reaches for first work against the mock: param, info, mission_raw,
telemetry."""

from __future__ import annotations

import math

import pytest
from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from mock_clients import MavsdkSide
from test_mavsdk_flight import wait_for

from policies.world.scenario import load
from sitl_mock.geodesy import Origin

pytestmark = pytest.mark.slow  # a real process: seconds each
TINY = load("tiny")


@pytest.mark.mock(scenario="tiny", speedup=2.0, extra=["--local-origin", "boot", "--bat1-capacity", "-1"])
async def test_param_info_mission_raw_and_telemetry_plugins(mavsdk_mock: MavsdkSide) -> None:
    system = mavsdk_mock.system
    param, info, mission = ParamAsync(system), InfoAsync(system), MissionRawAsync(system)
    tel = TelemetryAsync(system)
    plugins = [param, info, mission, tel]
    try:
        # param: the whole list, PX4's defaults, INT32 bytewise, an out-of-range value answered.
        everything = await param.get_all_params()
        names = {p.name for p in everything.int_params} | {p.name for p in everything.float_params}
        assert {"COM_OBL_RC_ACT", "NAV_RCL_ACT", "BAT_LOW_THR", "BAT1_CAPACITY", "MIS_TAKEOFF_ALT"} <= names
        assert await param.get_param_int("NAV_RCL_ACT") == 2
        assert await param.get_param_float("BAT1_CAPACITY") == -1.0
        assert await param.get_param_float("BAT_LOW_THR") == pytest.approx(0.15)
        await param.set_param_int("COM_OBL_RC_ACT", 4)
        assert await param.get_param_int("COM_OBL_RC_ACT") == 4
        await param.set_param_float("COM_OF_LOSS_T", 120.0)  # beyond PX4's metadata range: stored anyway
        assert await param.get_param_float("COM_OF_LOSS_T") == pytest.approx(120.0)

        # info: AUTOPILOT_VERSION as PX4 packs it.
        version = await info.get_version()
        assert (version.flight_sw_major, version.flight_sw_minor) == (1, 15)
        await info.get_identification()
        await info.get_product()

        # mission_raw: an empty mission downloads as no items; clearing is acknowledged.
        assert list(await mission.download_mission()) == []
        await mission.clear_mission()

        # telemetry: home and position in PX4's frame, the battery, the mode.
        home = await tel.home()
        station = Origin()
        assert home.latitude_deg == pytest.approx(station.lat_deg, abs=1e-6)
        assert home.longitude_deg == pytest.approx(station.lon_deg, abs=1e-6)
        assert home.absolute_altitude_m == pytest.approx(station.alt_m, abs=0.01)
        pv = await wait_for(tel.subscribe_position_velocity_ned(),
                            lambda p: math.isfinite(p.position.north_m), 10)
        assert math.hypot(pv.position.north_m, pv.position.east_m) < 1e-3  # the boot position is (0, 0)
        battery = await wait_for(tel.subscribe_battery(), lambda b: math.isfinite(b.remaining_percent), 10)
        assert battery.remaining_percent == pytest.approx(100.0)
        gps = await wait_for(tel.subscribe_gps_info(), lambda g: g.num_satellites > 0, 10)
        assert gps.num_satellites == 14
        await wait_for(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10)
        health = await wait_for(tel.subscribe_health(), lambda h: h.is_home_position_ok, 10)
        assert health.is_global_position_ok and health.is_armable
    finally:
        for plugin in plugins:
            plugin.destroy()
