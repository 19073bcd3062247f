"""One flight from connecting to handing back, with the MQTT side around it (`fly`), or without
deciding when the collection ends (`fly_mission`, for the demo, which stops the mock first)."""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from functools import partial
from pathlib import Path

from companion.adapt import AdaptConfig, EstimateStore, Learning
from companion.flight.mission import FlightConfig, Mission
from companion.flight.safety import on_stop_signals
from companion.iot.packet_check import PacketRules
from companion.report.summary import FlightSummary, flight_plan, summarize
from companion.services import MqttServices
from companion.vehicle.clock import AutopilotClock
from companion.vehicle.interface import Vehicle, VehicleError
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle
from mqtt_link import FleetKey

log = logging.getLogger(__name__)


def current_slot(clock: AutopilotClock, slot_s: float) -> int | None:
    """The autopilot's slot now (floor(time / slot_s), as the mock and the flight number them), or
    None before its clock has been seen."""
    return math.floor(clock.now() / slot_s) if clock.started else None


async def fly(
    config: FlightConfig, connect: str, *, mqtt: str | None, uav_id: str, store: Path,
    keep_collecting: bool = False, ground_mqtt: str | None = None, adapt: AdaptConfig | None = None,
    iot_key: FleetKey | None = None, mavlink_key: bytes | None = None,
) -> FlightSummary:
    """One flight, from connecting to handing back; MQTT beside it when a broker is given. Packets are
    checked against the scenario (and, with `iot_key`, their nodes' authenticators) before they count.
    With `mavlink_key` the link is MAVLink 2 signed (`PymavlinkVehicle`), else MAVSDK's."""
    rules = PacketRules.of(config.scenario, iot_key)
    async with MqttServices(mqtt, uav_id=uav_id, store=store, ground_mqtt=ground_mqtt, rules=rules) as iot:
        mission = await fly_mission(config, connect, iot, adapt, mavlink_key=mavlink_key)
        if keep_collecting and iot.collector is not None and not mission.result.outcome.startswith("stopped"):
            stop = asyncio.Event()
            on_stop_signals(lambda _name: stop.set())
            log.info("flight over (%s); collecting IoT packets until stopped", mission.result.outcome)
            await stop.wait()
        elif iot.collector is not None:
            # The last slot's packets are still on their way.
            await asyncio.sleep(mission.clock.wall_seconds(config.scenario.uav.slot_s) + 0.3)
        summary = summarize(config.scenario, mission.policy, mission.result, iot.collector)
        iot.reporter.event("summary", summary.to_dict())
        return summary


def learning_for(config: FlightConfig, adapt: AdaptConfig, iot: MqttServices) -> Learning:
    """The learner of `--adapt`: estimates restored from the store, the believed world's optimum first."""
    store = EstimateStore(iot.store.path) if iot.store is not None else None
    learning = Learning(config.scenario, adapt, config.policy, iot.reporter, iot.collector, store)
    learning.restore()
    learning.initial_plan()
    return learning


async def fly_mission(config: FlightConfig, connect: str, iot: MqttServices, adapt: AdaptConfig | None = None,
                      *, register: Callable[[Mission], None] | None = None,
                      mavlink_key: bytes | None = None) -> Mission:
    """Connect, fly, hand back; the mission (its result, its clock) is returned whatever the outcome.

    SIGINT and SIGTERM stop it, unless the caller `register`s it instead (a caller flying several
    missions at once, which stops them all on a signal itself)."""
    vehicle: Vehicle
    if mavlink_key is None:
        vehicle = MavsdkVehicle(config.system_id)
    else:
        # Imported here: pymavlink adds a tenth of a second to every start, signed or not.
        from companion.vehicle.pymavlink_vehicle import PymavlinkVehicle

        vehicle = PymavlinkVehicle(mavlink_key, config.system_id)
    learning = learning_for(config, adapt, iot) if adapt is not None else None
    mission = Mission(config, vehicle, iot.reporter, iot.collector, learning)
    if iot.collector is not None:
        iot.collector.follow_clock(partial(current_slot, mission.clock, config.scenario.uav.slot_s))
    if register is None:
        on_stop_signals(mission.stop)
    else:
        register(mission)
    # What a ground station needs to draw this flight and judge it (docs/ground.md, "The plan event").
    iot.reporter.event("plan", flight_plan(config.scenario, mission.policy))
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
