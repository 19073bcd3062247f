"""The mock autopilot: wires the vehicle, its MAVLink links, the world and the faults, and runs them.

One asyncio loop: datagrams are handled as they arrive; a tick at a modest wall rate advances
the world, opens slots (IoT draws, the ground-truth record), and sends the streams that are due.
"""

from __future__ import annotations

import asyncio
import logging
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from mqtt_link import FleetKey
from policies.world.route import RouteGeometry, energy_units, global_location
from policies.world.scenario import Scenario
from sitl_mock.battery import Battery
from sitl_mock.clock import WorldClock
from sitl_mock.commands import ACCEPTED, execute
from sitl_mock.control import open_control_channel
from sitl_mock.draws import CommonDraws
from sitl_mock.faults import ROUTE_ALTITUDE_TOLERANCE_M, Fault, FaultEffects, FaultSchedule
from sitl_mock.flight import FlightController, LandedState, Px4Behaviour
from sitl_mock.geodesy import Origin
from sitl_mock.iot import IoTNodes
from sitl_mock.iot_publisher import BrokerAddress, IoTPublisher
from sitl_mock.kinematics import Motion
from sitl_mock.link import Link, LinkAddress, mavlink
from sitl_mock.params import ParamError, Parameters, px4_parameters
from sitl_mock.px4_modes import FlightMode
from sitl_mock.setpoints import SetpointError, parse_local_ned
from sitl_mock.station import ChargingStation
from sitl_mock.telemetry import Streams, build
from sitl_mock.truth_log import SCHEMA, GroundTruthLog
from sitl_mock.vehicle import Vehicle

log = logging.getLogger("sitl_mock")

# The world advances in ticks of about TICK_WORLD_S, never faster than MAX_TICK_HZ on the wall.
TICK_WORLD_S = 0.05
MAX_TICK_HZ = 100.0
# Longest world step taken at once, in ticks: a tick that comes late (the process was starved of
# the CPU) steps through the gap in pieces of at most this, so that the vehicle does not teleport
# and the world loses no time (the battery drains for every world second that the clock shows).
MAX_STEP_TICKS = 10
REJECT_REPORT_EVERY_S = 2.0  # wall seconds between reports of rejected setpoints
# PX4's mavlink_log text holds 127 characters; the STATUSTEXT stream sends it in chunks of 50
# with one id (mavlink/streams/STATUSTEXT.hpp).
STATUSTEXT_MAX = 127
STATUSTEXT_CHUNK = 50
FTP_NAK = 129  # MAVLink FTP opcode
FTP_ERR_UNKNOWN_COMMAND = 7
SETTLE_S = 2.0  # wall seconds, at exit, for the broker to acknowledge what is in flight

SEVERITY = {"offboard_lost": mavlink.MAV_SEVERITY_CRITICAL, "fault": mavlink.MAV_SEVERITY_WARNING,
            "command_refused": mavlink.MAV_SEVERITY_WARNING,
            "setpoint_rejected": mavlink.MAV_SEVERITY_WARNING}


class StartupError(RuntimeError):
    """A socket the mock needs could not be opened (a port in use, an address not ours)."""


@dataclass(frozen=True)
class MockConfig:
    scenario: Scenario
    connect: tuple[str, ...] = ("udpout://127.0.0.1:14540",)
    mqtt: str | None = None
    speedup: float = 1.0
    seed: int = 0
    log_path: Path | None = None
    faults: tuple[Fault, ...] = ()
    control_port: int | None = None
    over_route_m: float | None = None
    """Cross-track distance within which packets are heard; None: the scenario's `iot.radio_range_m`."""
    duration_s: float | None = None
    """World seconds to run; None: until stopped."""
    start: str = "station"
    """Where the vehicle boots (on the ground): "station" or "route" (the first route corner)."""
    battery_capacity_mah: float = 5000.0
    """The battery's true capacity (it sets the reported current and mAh consumed)."""
    bat1_capacity_mah: float | None = None
    """BAT1_CAPACITY as the autopilot is configured: None = the true capacity; -1 = PX4's default."""
    local_origin: str = "boot"
    """"boot": LOCAL_POSITION_NED's origin where the vehicle boots (EKF2); "scenario": the scenario's."""
    behaviour: Px4Behaviour = field(default_factory=Px4Behaviour)
    iot_key: FleetKey | None = None
    """The fleet key the IoT nodes sign their packets with (None: unsigned packets)."""
    mavlink_key: bytes | None = None
    """The MAVLink 2 signing key (None: unsigned links, as PX4 with MAV_SIGN_CFG 0)."""
    params: tuple[tuple[str, float], ...] = ()
    """Parameters set at boot, after the scenario's (as `param set` in a PX4 SITL startup script)."""


class Autopilot:
    def __init__(self, config: MockConfig) -> None:
        self.config = config
        sc = config.scenario
        self.scenario = sc
        self.clock = WorldClock(config.speedup)
        # Common random numbers: the draws depend on the seed and their key only, not on the policy.
        draws = CommonDraws(config.seed)
        self.iot = IoTNodes(sc, draws)
        self.station = ChargingStation(sc, draws)
        self.route = RouteGeometry.of(sc)
        if config.start == "station":
            start_n, start_e = sc.flight.station_ned
        elif config.start == "route":
            start_n, start_e = sc.flight.route_ned[0]
        else:
            raise ValueError(f"start {config.start!r}: expected 'station' or 'route'")
        max_speed = max(12.0, 1.2 * max(sc.uav.speeds_mps))
        bat1 = config.bat1_capacity_mah
        self.params: Parameters = px4_parameters(config.battery_capacity_mah if bat1 is None else bat1,
                                                 max_speed)
        # The vehicle the scenario states (docs/flight-world.md): the flight world plans with these.
        vehicle = sc.vehicle
        stated = {"MPC_ACC_HOR": vehicle.acceleration_mps2, "MPC_Z_VEL_MAX_UP": vehicle.climb_mps,
                  "MPC_Z_VEL_MAX_DN": vehicle.descent_mps, "MPC_LAND_SPEED": vehicle.land_speed_mps,
                  "MPC_TKO_SPEED": vehicle.takeoff_speed_mps, "COM_DISARM_LAND": vehicle.disarm_s,
                  "COM_SPOOLUP_TIME": vehicle.spoolup_s}
        for name, value in (*stated.items(), *config.params):
            self.params.set(name, value)
        self.over_route_m = sc.iot.radio_range_m if config.over_route_m is None else config.over_route_m
        self.battery = Battery(sc, config.battery_capacity_mah)
        motion = Motion(start_n, start_e, 0.0)
        self.faults = FaultEffects()
        self.controller = FlightController(motion, self.battery, self.params, (start_n, start_e, 0.0),
                                           self._event, config.behaviour)
        if config.local_origin not in ("boot", "scenario"):
            raise ValueError(f"local origin {config.local_origin!r}: expected 'boot' or 'scenario'")
        local_origin = (start_n, start_e) if config.local_origin == "boot" else (0.0, 0.0)
        self.vehicle = Vehicle(sc, self.clock, self.controller, self.battery, self.params, Origin(),
                               self.faults, local_origin)
        self._statustext_id = 0
        self.streams = Streams(config.speedup)
        self.schedule = FaultSchedule(list(config.faults))
        broker = BrokerAddress.parse(config.mqtt) if config.mqtt else None
        self.mqtt_shown = broker.url if broker is not None else None  # never the password
        self.publisher = IoTPublisher(broker, key=config.iot_key)
        self.truth = GroundTruthLog(config.log_path)
        self.links = [Link(LinkAddress.parse(url), self._on_message, config.mavlink_key, link_id=i)
                      for i, url in enumerate(config.connect)]
        self.slot = -1
        self.along = 0.0
        self.last_step = 0.0
        self.tick_wall = min(max(TICK_WORLD_S / config.speedup, 1.0 / MAX_TICK_HZ), TICK_WORLD_S)
        self.max_step = MAX_STEP_TICKS * self.tick_wall * config.speedup
        self.packets_drawn = 0
        self.packets_suppressed = 0
        self.slots_over_route = 0
        self.setpoints_rejected = 0
        self.commands_refused = 0
        self._last_reject_report = -math.inf
        self._stop = asyncio.Event()
        self.control_port: int | None = None

    # ------------------------------------------------------------------ running
    async def open(self) -> asyncio.DatagramTransport | None:
        """Open the MAVLink links and the control channel; StartupError naming the one that failed."""
        for link, url in zip(self.links, self.config.connect, strict=True):
            try:
                await link.open()
            except OSError as exc:
                raise StartupError(f"--connect {url}: cannot open the link ({exc.strerror or exc})") from None
        if self.config.control_port is None:
            return None
        try:
            control, self.control_port = await open_control_channel(self, self.config.control_port)
        except OSError as exc:
            for link in self.links:
                link.close()
            raise StartupError(f"--control-port {self.config.control_port}: cannot listen "
                               f"({exc.strerror or exc})") from None
        return control

    async def run(self) -> dict[str, Any]:
        control = await self.open()
        tasks = [asyncio.create_task(self.publisher.run(), name="iot-publisher")]
        self.truth.write({"kind": "start", "schema": SCHEMA, "t": 0.0, "scenario": self.scenario.name,
                          "fingerprint": self.scenario.fingerprint(), "speedup": self.config.speedup,
                          "seed": self.config.seed, "home_ned": list(self.controller.home),
                          "local_origin_ned": list(self.vehicle.local_origin),
                          "station_ned": list(self.scenario.flight.station_ned),
                          "over_route_m": self.over_route_m, "connect": list(self.config.connect),
                          "mqtt": self.mqtt_shown, "iot_signed": self.config.iot_key is not None,
                          "control_port": self.control_port})
        log.info("ready: scenario %s, speedup %g, links %s, mqtt %s, control port %s",
                 self.scenario.name, self.config.speedup, ", ".join(self.config.connect),
                 self.mqtt_shown or "none", self.control_port)
        try:
            while not self._stop.is_set():
                try:
                    self.tick()
                except Exception:  # keep the vehicle talking; the traceback says what broke
                    log.exception("error in the world step; continuing")
                if self.config.duration_s is not None and self.clock.now() >= self.config.duration_s:
                    break
                await asyncio.sleep(self.tick_wall)
        finally:
            # Publishes in flight at the stop still count once the broker acknowledges them.
            await self.publisher.settle(SETTLE_S)
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            if control is not None:
                control.close()
            for link in self.links:
                link.close()
            summary = self.summary()
            self.truth.write({"kind": "summary", "t": round(self.clock.now(), 3), **summary})
            self.truth.close()
        return summary

    def stop(self) -> None:
        self._stop.set()

    def tick(self) -> None:
        now = self.clock.now()
        for fault in self.schedule.due(now, self.holds):
            self.apply_fault(fault, now)
        down = self.faults.link_down(now)
        for link in self.links:
            link.down = down
        self.controller.battery_known = self.vehicle.battery_known()
        # Step the world up to each slot boundary in turn, so that every slot opens with the state
        # at its exact start, however many slots one tick spans at a high speedup.
        t = self.last_step
        slot_s = self.scenario.uav.slot_s
        while True:
            boundary = (self.slot + 1) * slot_s
            end = min(boundary, now)
            self.advance(t, end)
            t = end
            if boundary > now:
                break
            self.slot += 1
            self.open_slot(self.slot, boundary)
        self.last_step = now
        wall = self.clock.wall()
        for msg_id in self.streams.due(wall):
            self.broadcast(msg_id)

    def advance(self, start: float, end: float) -> None:
        """The world from `start` to `end` (world s): flight, battery, station."""
        while end > start:
            piece = min(end, start + self.max_step)
            self.controller.step(piece, piece - start)
            start = piece
        m = self.controller.motion
        swapped = self.station.step(end, m.north, m.east, m.on_ground, self.controller.armed,
                                    self.battery.fraction >= 1.0)
        if swapped is not None:
            self.battery.swap()
            self._event("battery_swapped", f"Battery swapped after {swapped} slots", {"slots": swapped})

    # ------------------------------------------------------------------ slots and IoT
    def open_slot(self, slot: int, now: float) -> None:
        m = self.controller.motion
        proj = self.route.project(m.north, m.east, self.along)
        self.along = proj.along_m
        g = global_location(self.scenario, proj.along_m)
        cell, location = g // self.scenario.L, g % self.scenario.L
        airborne = not m.on_ground
        over_route = airborne and proj.cross_m <= self.over_route_m
        packets = []
        if over_route:
            self.slots_over_route += 1
            drawn = self.iot.send(cell, slot, now, battery=self.station.swaps)
            if self.faults.iot_stopped(now):
                self.packets_suppressed += len(drawn)
            else:
                packets = drawn
                self.packets_drawn += len(drawn)
                self.publisher.offer(drawn)
        c = self.controller
        self.truth.write({
            "kind": "slot", "t": round(now, 3), "slot": slot, "wall": round(self.clock.wall(), 3),
            "north": round(m.north, 3), "east": round(m.east, 3), "down": round(m.down, 3),
            "vn": round(m.vn, 3), "ve": round(m.ve, 3), "vd": round(m.vd, 3),
            "speed_mps": round(m.ground_speed, 3), "cmd_speed_mps": round(c.commanded_speed, 3),
            "mode": c.mode.label, "armed": c.armed, "landed_state": c.landed_state.name,
            "battery": round(self.battery.fraction, 6), "battery_reported": self.vehicle.battery_known(),
            "energy_units": energy_units(self.scenario, self.battery.fraction),
            "along_m": round(proj.along_m, 3), "cross_m": round(proj.cross_m, 3),
            "g": g, "cell": cell, "location": location, "over_route": over_route,
            "station_m": round(self.station.distance(m.north, m.east), 3),
            "packets_slot": len(packets), "packets_published": self.publisher.published,
            "packets_unpublished": self.publisher.unpublished,
            "setpoints_received": c.setpoints_received, "setpoints_rejected": self.setpoints_rejected,
        })

    # ------------------------------------------------------------------ faults
    def inject(self, fault: Fault) -> float:
        """A fault from the control channel: applied now, or at its time."""
        now = self.clock.now()
        if fault.when is None and (fault.at_s is None or fault.at_s <= now):
            self.apply_fault(fault, now)
        else:
            self.schedule.add(fault)
        return now

    def holds(self, when: str) -> bool:
        """Whether the vehicle is in the state a fault waits for (sitl_mock.faults.CONDITIONS)."""
        c, m = self.controller, self.controller.motion
        if when == "offboard_over_route":
            return (c.mode is FlightMode.OFFBOARD and c.armed and c.landed_state is LandedState.IN_AIR
                    and self.route.project(m.north, m.east, self.along).cross_m <= self.over_route_m
                    and abs(-m.down - self.scenario.flight.altitude_m) <= ROUTE_ALTITUDE_TOLERANCE_M)
        raise ValueError(f"unknown condition {when!r}")

    def apply_fault(self, fault: Fault, now: float) -> None:
        f, kind = self.faults, fault.kind
        details: dict[str, Any] = dict(fault.args)
        if kind == "link_drop":
            f.link_down_until = now + fault.arg("duration_s")
            # Nothing gets through while it lasts: the count a test compares with after the link is back.
            details["setpoints_received"] = self.controller.setpoints_received
        elif kind == "gps_glitch":
            f.gps_offset = (fault.arg("north_m"), fault.arg("east_m"))
            f.gps_until = now + fault.arg("duration_s")
        elif kind == "battery_unknown":
            f.battery_unknown_until = now + fault.arg("duration_s")
        elif kind == "battery_jump":
            before = self.battery.fraction
            to = fault.args.get("to")
            self.battery.set_fraction(to if to is not None else before + fault.args["by"])
            details.update(before=round(before, 6), after=round(self.battery.fraction, 6))
        elif kind == "battery_misreport":
            f.battery_reported = min(max(fault.arg("to"), 0.0), 1.0)
            f.battery_misreport_until = now + fault.arg("duration_s")
        elif kind == "refuse_offboard":
            self.controller.offboard_refusals = int(fault.arg("times"))
        elif kind == "pilot_takeover":
            self.controller.set_mode(FlightMode.POSCTL, now, "pilot")
        elif kind == "iot_stop":
            f.iot_stopped_until = now + fault.arg("duration_s")
        # The event is logged even while the link is down; STATUSTEXT then goes nowhere.
        self._event("fault", f"Fault injected: {kind}", {"fault": kind, **details})

    # ------------------------------------------------------------------ events
    def _event(self, kind: str, text: str, fields: dict[str, Any]) -> None:
        now = self.clock.now()
        self.truth.write({"kind": "event", "t": round(now, 3), "event": kind, "text": text, **fields})
        log.info("[t=%.1f] %s", now, text)
        self.statustext(SEVERITY.get(kind, mavlink.MAV_SEVERITY_INFO), text)

    def statustext(self, severity: int, text: str) -> None:
        """Send `text` as PX4 does: at most 127 characters, in chunks of 50 sharing one id."""
        data = text.encode()[:STATUSTEXT_MAX]
        self._statustext_id = (self._statustext_id + 1) % 65536
        chunks = [data[i:i + STATUSTEXT_CHUNK] for i in range(0, len(data), STATUSTEXT_CHUNK)] or [b""]
        for link in self.links:
            for seq, chunk in enumerate(chunks):
                link.send(link.mav.statustext_encode(severity, chunk, self._statustext_id, seq))

    def broadcast(self, msg_id: int) -> None:
        for link in self.links:
            try:
                msg = build(msg_id, self.vehicle, link.mav)
                if msg is not None:
                    link.send(msg)
            except Exception:  # one bad field must not stop the vehicle's other messages
                log.exception("could not send message %d", msg_id)

    # ------------------------------------------------------------------ incoming MAVLink
    def _on_message(self, link: Link, msg: Any) -> None:
        kind = msg.get_type()
        handler = _MESSAGE_HANDLERS.get(kind)
        if handler is not None:
            handler(self, link, msg)

    def _for_us(self, msg: Any) -> bool:
        return msg.target_system in (0, 1) and getattr(msg, "target_component", 0) in (0, 1)

    def _command(self, link: Link, msg: Any, params: list[float]) -> None:
        if not self._for_us(msg):
            return
        outcome = execute(int(msg.command), params, self.vehicle, self.streams)
        ack = link.mav.command_ack_encode(msg.command, outcome.result, 0, 0, msg.get_srcSystem(),
                                          msg.get_srcComponent())
        link.send(ack)
        if outcome.result != ACCEPTED:
            self.commands_refused += 1
            if outcome.result != mavlink.MAV_RESULT_UNSUPPORTED:
                self._event("command_refused", outcome.reason or "refused",
                            {"command": int(msg.command), "result": outcome.result})
            else:
                log.debug("unsupported command %d", msg.command)
        if outcome.then_send is not None:
            reply = build(outcome.then_send, self.vehicle, link.mav)
            if reply is not None:
                link.send(reply)

    def on_command_long(self, link: Link, msg: Any) -> None:
        self._command(link, msg, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                                  msg.param7])

    def on_command_int(self, link: Link, msg: Any) -> None:
        self._command(link, msg, [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                                  msg.z])

    def on_setpoint(self, link: Link, msg: Any) -> None:
        if not self._for_us(msg):
            return
        now = self.clock.now()
        try:
            setpoint = parse_local_ned(msg, self.controller.motion.yaw)
            if setpoint.position is not None:  # the reported frame's metres, in the scenario's
                setpoint = replace(setpoint, position=self.vehicle.from_local(*setpoint.position))
        except SetpointError as exc:
            self.setpoints_rejected += 1
            wall = self.clock.wall()
            if wall - self._last_reject_report >= REJECT_REPORT_EVERY_S:
                self._last_reject_report = wall
                self._event("setpoint_rejected", f"Setpoint rejected: {exc}",
                            {"reason": str(exc), "rejected_total": self.setpoints_rejected})
            return
        self.controller.offer_setpoint(setpoint, now)

    def on_unsupported_setpoint(self, link: Link, msg: Any) -> None:
        if not self._for_us(msg):
            return
        self.setpoints_rejected += 1
        wall = self.clock.wall()
        if wall - self._last_reject_report >= REJECT_REPORT_EVERY_S:
            self._last_reject_report = wall
            reason = f"{msg.get_type()} unsupported"
            self._event("setpoint_rejected", f"Setpoint rejected: {reason}",
                        {"reason": reason, "rejected_total": self.setpoints_rejected})

    def on_param_request_read(self, link: Link, msg: Any) -> None:
        if not self._for_us(msg):
            return
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
        if 0 <= msg.param_index < len(self.params.order):
            name = self.params.order[msg.param_index]
        if name in self.params:
            self._send_param(link, name)
        # PX4 stays silent about parameters it lacks; so does the mock.

    def on_param_request_list(self, link: Link, msg: Any) -> None:
        if self._for_us(msg):
            for name in self.params.order:
                self._send_param(link, name)

    def on_param_set(self, link: Link, msg: Any) -> None:
        if not self._for_us(msg):
            return
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
        spec = self.params.specs.get(name)
        if spec is None:
            log.warning("PARAM_SET of unknown parameter %r ignored", name)
            return
        try:
            value = self.params.set(name, Parameters.from_wire(spec, msg.param_value, msg.param_type))
            note = "" if spec.minimum <= value <= spec.maximum else \
                f" (outside [{spec.minimum:g}, {spec.maximum:g}]: flown as {self.params[name]:g})"
            self._event("param_set", f"Param {name} = {value:g}{note}", {"param": name, "value": value})
        except ParamError as exc:
            self._event("command_refused", f"PARAM_SET refused: {exc}", {"param": name})
        self._send_param(link, name)  # the stored value: the new one, or the old one if refused

    def _send_param(self, link: Link, name: str) -> None:
        value, kind = self.params.wire_value(name)
        link.send(link.mav.param_value_encode(name.encode(), value, kind, len(self.params.order),
                                              self.params.index(name)))

    def on_timesync(self, link: Link, msg: Any) -> None:
        if msg.tc1 == 0:
            link.send(link.mav.timesync_encode(int(self.clock.now() * 1e9), msg.ts1))

    def on_ping(self, link: Link, msg: Any) -> None:
        # mavlink_receiver.cpp handle_message_ping: a request (target 0/0) goes back to its sender.
        if msg.target_system == 0 and msg.target_component == 0:
            link.send(link.mav.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                           msg.get_srcComponent()))

    def on_file_transfer(self, link: Link, msg: Any) -> None:
        """MAVLink FTP, which PX4 has (mavlink_ftp.cpp) and the mock has not: every request gets a NAK
        "unknown command", so that a client (MAVProxy's parameter download) falls back at once."""
        if msg.target_system not in (0, 1) or msg.target_component not in (0, 1):
            return
        request = bytes(msg.payload)
        seq = int.from_bytes(request[0:2], "little")
        header = ((seq + 1) % 65536).to_bytes(2, "little") + bytes([request[2], FTP_NAK, 1, request[3], 0, 0])
        payload = header + bytes(4) + bytes([FTP_ERR_UNKNOWN_COMMAND])
        link.send(link.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                         list(payload.ljust(251, b"\0"))))

    # The mission protocol (mavlink_mission.cpp) over an empty store: a download gets a count of 0,
    # a clear or an empty upload is acknowledged, items cannot be stored.
    def on_mission_request_list(self, link: Link, msg: Any) -> None:
        if self._for_us(msg):
            link.send(link.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                    msg.mission_type))

    def on_mission_clear_all(self, link: Link, msg: Any) -> None:
        if self._for_us(msg):
            self._mission_ack(link, msg, mavlink.MAV_MISSION_ACCEPTED)

    def on_mission_count(self, link: Link, msg: Any) -> None:
        if not self._for_us(msg):
            return
        if msg.count == 0:
            self._mission_ack(link, msg, mavlink.MAV_MISSION_ACCEPTED)
        else:
            self._event("command_refused", f"Mission upload of {msg.count} items refused: no mission store",
                        {"command": "MISSION_COUNT", "result": mavlink.MAV_MISSION_NO_SPACE})
            self._mission_ack(link, msg, mavlink.MAV_MISSION_NO_SPACE)

    def on_mission_request(self, link: Link, msg: Any) -> None:
        if self._for_us(msg):  # there is no item to send
            self._mission_ack(link, msg, mavlink.MAV_MISSION_INVALID_SEQUENCE)

    def _mission_ack(self, link: Link, msg: Any, result: int) -> None:
        link.send(link.mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                              getattr(msg, "mission_type", 0)))

    # ------------------------------------------------------------------ reports
    def status(self) -> dict[str, Any]:
        m, c = self.controller.motion, self.controller
        return {"t": round(self.clock.now(), 3), "slot": self.slot, "mode": c.mode.label, "armed": c.armed,
                "landed_state": c.landed_state.name, "north": round(m.north, 3), "east": round(m.east, 3),
                "down": round(m.down, 3), "speed_mps": round(m.ground_speed, 3),
                "battery": round(self.battery.fraction, 6),
                "energy_units": energy_units(self.scenario, self.battery.fraction),
                "setpoints_received": c.setpoints_received,
                "offboard_over_route": self.holds("offboard_over_route"), **self.summary()}

    def summary(self) -> dict[str, Any]:
        return {"slots": self.slot + 1, "slots_over_route": self.slots_over_route,
                "packets_drawn": self.packets_drawn, "packets_published": self.publisher.published,
                "packets_unpublished": self.publisher.unpublished,
                "packets_pending": self.publisher.pending(), "packets_suppressed": self.packets_suppressed,
                "battery_swaps": self.station.swaps, "setpoints_rejected": self.setpoints_rejected,
                "commands_refused": self.commands_refused,
                "bad_mavlink": sum(link.bad_count for link in self.links),
                "mavlink_unsigned_refused": sum(link.refused_unsigned for link in self.links)}


_MESSAGE_HANDLERS = {
    "COMMAND_LONG": Autopilot.on_command_long,
    "COMMAND_INT": Autopilot.on_command_int,
    "SET_POSITION_TARGET_LOCAL_NED": Autopilot.on_setpoint,
    "SET_POSITION_TARGET_GLOBAL_INT": Autopilot.on_unsupported_setpoint,
    "SET_ATTITUDE_TARGET": Autopilot.on_unsupported_setpoint,
    "PARAM_REQUEST_READ": Autopilot.on_param_request_read,
    "PARAM_REQUEST_LIST": Autopilot.on_param_request_list,
    "PARAM_SET": Autopilot.on_param_set,
    "TIMESYNC": Autopilot.on_timesync,
    "PING": Autopilot.on_ping,
    "FILE_TRANSFER_PROTOCOL": Autopilot.on_file_transfer,
    "MISSION_REQUEST_LIST": Autopilot.on_mission_request_list,
    "MISSION_CLEAR_ALL": Autopilot.on_mission_clear_all,
    "MISSION_COUNT": Autopilot.on_mission_count,
    "MISSION_REQUEST_INT": Autopilot.on_mission_request,
    "MISSION_REQUEST": Autopilot.on_mission_request,
}
