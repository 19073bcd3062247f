"""One flight from connecting to handing back, with the MQTT side around it (`fly`), or without
deciding when the collection ends (`fly_mission`, for the demo, which stops the mock first)."""

from __future__ import annotations

import asyncio
import logging
from pathlib import Path

from companion.flight.mission import FlightConfig, Mission
from companion.flight.safety import on_stop_signals
from companion.report.summary import FlightSummary, summarize
from companion.services import MqttServices
from companion.vehicle.interface import VehicleError
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle

log = logging.getLogger(__name__)


async def fly(
    config: FlightConfig, connect: str, *, mqtt: str | None, uav_id: str, store: Path,
    keep_collecting: bool = False, ground_mqtt: str | None = None,
) -> FlightSummary:
    """One flight, from connecting to handing back; MQTT beside it when a broker is given."""
    async with MqttServices(mqtt, uav_id=uav_id, store=store, ground_mqtt=ground_mqtt) as iot:
        mission = await fly_mission(config, connect, iot)
        if keep_collecting and iot.collector is not None and not mission.result.outcome.startswith("stopped"):
            stop = asyncio.Event()
            on_stop_signals(lambda _name: stop.set())
            log.info("flight over (%s); collecting IoT packets until stopped", mission.result.outcome)
            await stop.wait()
        elif iot.collector is not None:
            # The last slot's packets are still on their way.
            await asyncio.sleep(mission.clock.wall_seconds(config.scenario.uav.slot_s) + 0.3)
        return summarize(config.scenario, config.policy, mission.result, iot.collector)


async def fly_mission(config: FlightConfig, connect: str, iot: MqttServices) -> Mission:
    """Connect, fly, hand back; the mission (its result, its clock) is returned whatever the outcome."""
    vehicle = MavsdkVehicle()
    mission = Mission(config, vehicle, iot.reporter, iot.collector)
    on_stop_signals(mission.stop)
    connecting = asyncio.ensure_future(vehicle.connect(connect))
    try:
        # A signal while waiting for the autopilot ends the wait too.
        while not connecting.done() and mission.stop_requested is None:
            await asyncio.wait({connecting}, timeout=0.1)
        if mission.stop_requested is not None:
            connecting.cancel()
            mission.result.outcome = mission.stop_requested
            return mission
        connecting.result()
    except VehicleError as exc:
        log.error("%s", exc)
        mission.result.outcome = f"vehicle_error: {exc}"
    else:
        await mission.run()
    finally:
        await vehicle.close()
    return mission
