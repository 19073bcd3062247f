"""`companion`: fly the learned speed policy beside an autopilot (`fly`), or show it all at once (`demo`)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from pathlib import Path

import numpy as np

from companion.adapt.options import AdaptOptionError, adapt_config, add_adapt_arguments
from companion.demo import add_demo
from companion.flight.mission import FlightConfig
from companion.flight.speed_policy import PolicyLoadError, SpeedPolicy
from companion.iot.broker import BrokerAddress, BrokerUrlError
from companion.iot.packet_store import PacketStore, PacketStoreError
from companion.iot.topics import check_uav_id
from companion.report.summary import PACKETS_LOST, table
from companion.run import fly
from companion.vehicle.anchor import HOME_TOLERANCE_M, PX4_SITL_HOME
from companion.vehicle.connection_url import ConnectionUrlError, check_connection_url
from companion.vehicle.mavsdk_vehicle import PX4_SYSTEM_ID
from mavlink_link import load_signing_key
from mqtt_link import FleetKey, FleetKeyError
from policies.commands.options import integer, number
from policies.io import OutputPathError, check_writable_file, dumps_finite
from policies.world.scenario import ScenarioError, load

log = logging.getLogger("companion")

# Exit codes a supervisor can act on.
EXIT_OK = 0
EXIT_USAGE = 2
EXIT_VEHICLE = 3
EXIT_TAKEOVER = 4
EXIT_PACKETS_LOST = 5
RESERVED_UAV_IDS = ("nodes", "ground")
"""Accounts of the documented broker ACL (config/mosquitto/acl) that no UAV may be named after."""


def _add_fly(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("fly", help="connect to an autopilot and fly the policy along the route")
    p.add_argument("--connect", default="udpin://0.0.0.0:14540", metavar="URL",
                   help="MAVLink link, as MAVSDK spells it (default udpin://0.0.0.0:14540)")
    p.add_argument("--scenario", required=True, help="scenario name (paper, tiny) or TOML file")
    p.add_argument("--policy", metavar="ARTIFACT|fixed:LEVEL",
                   help="policy artifact directory, a table from `policies export --format table`, "
                        "or fixed:LEVEL (one speed level everywhere)")
    p.add_argument("--mqtt", metavar="URL",
                   help="broker for the IoT packets and the reports, mqtt[s]://[USER@]HOST[:PORT][?OPTIONS] "
                        "(credentials and TLS: docs/mqtt-security.md)")
    p.add_argument("--ground-mqtt", metavar="URL",
                   help="ground broker the stored packets are forwarded to (fastorslow/uav/<id>/data)")
    p.add_argument("--iot-key-file", type=Path, metavar="FILE",
                   help="fleet key: refuse every packet without its node's authenticator "
                        "(docs/mqtt-security.md)")
    p.add_argument("--mavlink-key-file", type=Path, metavar="FILE",
                   help="MAVLink 2 signing key (one line of 64 hex digits): fly over a signed pymavlink link "
                        "instead of MAVSDK, for an autopilot with MAV_SIGN_CFG set (docs/mavlink-signing.md)")
    p.add_argument("--uav-id", default="uav1", help="name under fastorslow/uav/ (default uav1)")
    p.add_argument("--take-over", action="store_true", help="take over a vehicle already flying")
    p.add_argument("--system-id", type=int, default=PX4_SYSTEM_ID, metavar="N",
                   help="fly only the autopilot with this MAVLink system id (default 1, PX4's MAV_SYS_ID); "
                        "other systems heartbeating on the link are ignored")
    p.add_argument("--station", default=f"{PX4_SITL_HOME[0]},{PX4_SITL_HOME[1]}", metavar="LAT,LON",
                   help="where the scenario's charging station is on earth; the autopilot's home must be "
                        f"within {HOME_TOLERANCE_M:g} m of it (default PX4 SITL's home {PX4_SITL_HOME[0]},"
                        f"{PX4_SITL_HOME[1]})")
    p.add_argument("--fly-any-world", action="store_true",
                   help="fly a policy made in another world than the flight world (e.g. the paper's)")
    p.add_argument("--charges", type=integer(1, 1_000_000), metavar="N",
                   help="end on the route after N charges")
    p.add_argument("--slots", type=integer(1, 10**9), metavar="N", help="end after N slots")
    p.add_argument("--speedup", type=number(0.0, 1000.0, low_open=True), metavar="K",
                   help="the autopilot's clock runs K× the wall clock, as the mock's --speedup K "
                        "(default: measured)")
    p.add_argument("--store", type=Path, default=Path("companion-packets.sqlite"), metavar="FILE",
                   help="durable packet store (SQLite; default ./companion-packets.sqlite)")
    p.add_argument("--slot-log", type=Path, metavar="FILE", help="each slot as seen and flown (JSON lines)")
    p.add_argument("--keep-collecting", action="store_true",
                   help="after the flight ends (or is taken over), keep collecting IoT packets until stopped")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object, last line")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    add_adapt_arguments(p)
    p.set_defaults(run=_fly)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="companion", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_fly(sub)
    add_demo(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse has printed its one error line (or --help)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, stream=sys.stderr,
                        format="companion: %(name)s: %(message)s")
    # amqtt's state machine (the embedded broker) logs every transition at INFO.
    logging.getLogger("transitions").setLevel(logging.WARNING)
    code: int = args.run(args)
    return code


def _lat_lon(text: str) -> tuple[float, float]:
    lat_text, _, lon_text = text.partition(",")
    try:
        lat, lon = float(lat_text), float(lon_text)
    except ValueError:
        raise ValueError(f"--station {text!r}: expected LAT,LON in degrees (47.397742,8.545594)") from None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError(f"--station {text!r}: latitude must be within ±90°, longitude within ±180°")
    return lat, lon


def _fly(args: argparse.Namespace) -> int:
    # Everything is checked here, before anything connects or arms: one line, exit 2.
    try:
        check_connection_url(args.connect)
        scenario = load(args.scenario)
        adapt = adapt_config(args)
        if args.policy is None and adapt is None:
            raise AdaptOptionError("--policy is required (or --adapt: it flies the believed world's optimum)")
        if adapt is not None and args.mqtt is None:
            raise AdaptOptionError("--adapt needs --mqtt: the IoT packets are what it learns p from")
        # Without --policy the learner's first plan (the believed world's optimum) replaces this one
        # before the flight begins.
        policy = (SpeedPolicy.from_argument(args.policy, scenario, args.fly_any_world)
                  if args.policy is not None
                  else SpeedPolicy(np.zeros((scenario.G, scenario.E + 1), dtype=np.int64), scenario))
        for flag, url in (("--mqtt", args.mqtt), ("--ground-mqtt", args.ground_mqtt)):
            if url is not None:
                try:
                    BrokerAddress.parse(url)
                except BrokerUrlError as exc:
                    raise BrokerUrlError(f"{flag}: {exc}") from None
        if args.ground_mqtt is not None and args.mqtt is None:
            raise BrokerUrlError("--ground-mqtt needs --mqtt (the packets are collected there first)")
        if not 1 <= args.system_id <= 255:
            raise ValueError(f"--system-id {args.system_id}: expected a MAVLink system id, 1 to 255")
        station = _lat_lon(args.station)
        _check_uav_id(args.uav_id)
        key = FleetKey.load(args.iot_key_file) if args.iot_key_file is not None else None
        mavlink_key = load_signing_key(args.mavlink_key_file) if args.mavlink_key_file is not None else None
        if args.slot_log is not None:
            check_writable_file(args.slot_log)
        if args.mqtt is not None:
            _check_store(args.store)
    except OutputPathError as exc:
        return _usage_error(str(exc))
    except (ScenarioError, PolicyLoadError, BrokerUrlError, AdaptOptionError, ConnectionUrlError,
            FleetKeyError, ValueError, PacketStoreError) as exc:
        return _usage_error(str(exc))
    if args.mqtt is not None and key is None:
        log.warning("no --iot-key-file: IoT packets are not authenticated (anyone who may publish on the "
                    "broker can pass for a node)")
    config = FlightConfig(scenario=scenario, policy=policy, take_over=args.take_over, charges=args.charges,
                          max_slots=args.slots, speedup=args.speedup, slot_log=args.slot_log,
                          station_lat_lon=station, system_id=args.system_id)
    summary = asyncio.run(fly(config, args.connect, mqtt=args.mqtt, uav_id=args.uav_id, store=args.store,
                              keep_collecting=args.keep_collecting, ground_mqtt=args.ground_mqtt,
                              adapt=adapt, iot_key=key, mavlink_key=mavlink_key))
    print(table(summary))
    if args.json:
        print(dumps_finite(summary.to_dict()), flush=True)
    if summary.outcome == PACKETS_LOST:
        return EXIT_PACKETS_LOST
    if summary.outcome in ("pilot_takeover", "disarmed"):
        return EXIT_TAKEOVER
    if summary.outcome.startswith("vehicle_error") or summary.outcome in ("telemetry_lost", "position_jump"):
        return EXIT_VEHICLE
    return EXIT_OK



def _usage_error(message: str) -> int:
    print(f"companion: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def _check_uav_id(uav_id: str) -> None:
    check_uav_id(uav_id)
    if uav_id in RESERVED_UAV_IDS or len(uav_id) > 64:
        raise ValueError(f"--uav-id {uav_id!r}: at most 64 characters, and not "
                         f"{' or '.join(RESERVED_UAV_IDS)} (accounts of the broker's ACL)")


def _check_store(path: Path) -> None:
    """The packet store can be written and, if it exists, is a packet store (it is opened and closed)."""
    try:
        check_writable_file(path)
    except OutputPathError as exc:
        raise ValueError(f"--store {exc}") from None
    try:
        PacketStore(path).close()
    except PacketStoreError as exc:
        raise PacketStoreError(f"--store {exc}") from None
    except OSError as exc:
        raise ValueError(f"--store {path}: cannot open ({exc})") from None
