"""`sitl-mock`: run the mock PX4 autopilot for a scenario."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import math
import signal
import sys
from pathlib import Path

from mavlink_link import load_signing_key
from mqtt_link import BrokerAddress, BrokerUrlError, FleetKey, FleetKeyError
from policies.commands.options import integer, number
from policies.io import OutputPathError, check_writable_file, dumps_finite
from policies.world.scenario import ScenarioError, load
from sitl_mock.autopilot import Autopilot, MockConfig, StartupError
from sitl_mock.faults import FaultError, parse_schedule_entry
from sitl_mock.flight import Px4Behaviour
from sitl_mock.link import LinkAddress
from sitl_mock.params import px4_parameters

EXIT_USAGE = 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sitl-mock", description=__doc__,
        epilog="See docs/sitl_mock.md for the behaviour, the faults and the log schema.")
    p.add_argument("--scenario", required=True, help="scenario name (paper, tiny) or TOML file")
    p.add_argument("--connect", action="append", metavar="URL",
                   help="MAVLink link, udpout://HOST:PORT or udpin://HOST:PORT; repeatable "
                        "(default udpout://127.0.0.1:14540)")
    p.add_argument("--mqtt", metavar="URL",
                   help="broker for the IoT packets, mqtt[s]://[USER@]HOST[:PORT][?OPTIONS] "
                        "(credentials and TLS: docs/mqtt-security.md)")
    p.add_argument("--iot-key-file", type=Path, metavar="FILE",
                   help="fleet key the IoT nodes sign their packets with (one line of hex digits)")
    p.add_argument("--mavlink-key-file", type=Path, metavar="FILE",
                   help="sign every MAVLink message, refuse unsigned ones (64 hex digits; "
                        "docs/mavlink-signing.md)")
    p.add_argument("--speedup", type=number(0.0, 1000.0, low_open=True), default=1.0, metavar="K",
                   help="world runs K× the wall clock, 0 < K ≤ 1000")
    p.add_argument("--seed", type=integer(0, 2**63 - 1), default=0,
                   help="seed of the IoT draws and charging times")
    p.add_argument("--log", type=Path, metavar="FILE", help="ground-truth JSON-lines log")
    p.add_argument("--fault", action="append", default=[], metavar="AT:KIND[:NAME=VALUE,...]",
                   help="schedule a fault at world time AT s, e.g. 30:link_drop:duration_s=5; repeatable")
    p.add_argument("--control-port", type=integer(0, 65535), metavar="PORT",
                   help="UDP JSON control channel on 127.0.0.1:PORT (0: any free port, printed)")
    p.add_argument("--over-route-m", type=number(0.0, 10_000.0), default=None,
                   help="cross-track distance within which the UAV hears the nodes (m; default: the "
                        "scenario's iot.radio_range_m)")
    p.add_argument("--start", choices=["station", "route"], default="station",
                   help="where the vehicle boots on the ground (home): the station or the first route corner")
    p.add_argument("--duration", type=number(0.0, 1e9, low_open=True), metavar="S",
                   help="stop after S world seconds")
    p.add_argument("--local-origin", choices=["boot", "scenario"], default="boot",
                   help="LOCAL_POSITION_NED's origin: where the vehicle boots, as EKF2 sets it (default), "
                        "or the scenario's frame")
    p.add_argument("--mode-after-disarm", choices=["px4", "stay"], default="px4",
                   help="px4: after disarming, back to the last user-chosen mode that allows arming "
                        "(UserModeIntention); stay: keep LAND/RTL")
    p.add_argument("--rc", choices=["present", "absent"], default="present",
                   help="an RC transmitter is connected (absent: offboard loss falls back to NAV_RCL_ACT)")
    p.add_argument("--bat1-capacity", type=float, metavar="MAH",
                   help="BAT1_CAPACITY as configured (default: the true 5000 mAh; -1: unknown, as PX4 ships)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a PX4 parameter at boot, e.g. COM_OF_LOSS_T=5 (repeatable)")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    return p


def _boot_params(entries: list[str]) -> tuple[tuple[str, float], ...]:
    """`--param NAME=VALUE` entries, checked against the mock's parameter table."""
    known = px4_parameters(5000.0, 12.0)
    params = []
    for entry in entries:
        name, sep, text = entry.partition("=")
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not sep or name not in known or not math.isfinite(value):
            raise ValueError(f"--param {entry!r}: expected NAME=VALUE with a known PX4 parameter name "
                             "and a finite number")
        params.append((name, value))
    return tuple(params)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, stream=sys.stderr,
                        format="sitl-mock: %(message)s")
    try:
        scenario = load(args.scenario)
        connect = tuple(args.connect or ["udpout://127.0.0.1:14540"])
        for url in connect:
            LinkAddress.parse(url)
        if args.mqtt is not None:
            BrokerAddress.parse(args.mqtt)
        key = FleetKey.load(args.iot_key_file) if args.iot_key_file is not None else None
        mavlink_key = load_signing_key(args.mavlink_key_file) if args.mavlink_key_file is not None else None
        if args.log is not None:
            check_writable_file(args.log)
        faults = tuple(parse_schedule_entry(f) for f in args.fault)
        config = MockConfig(scenario=scenario, connect=connect, mqtt=args.mqtt, speedup=args.speedup,
                            seed=args.seed, log_path=args.log, faults=faults, control_port=args.control_port,
                            over_route_m=args.over_route_m, duration_s=args.duration, start=args.start,
                            bat1_capacity_mah=_bat1_capacity(args.bat1_capacity),
                            local_origin=args.local_origin,
                            behaviour=Px4Behaviour(mode_after_disarm=args.mode_after_disarm == "px4",
                                                   rc=args.rc == "present"),
                            iot_key=key, mavlink_key=mavlink_key, params=_boot_params(args.param))
        autopilot = Autopilot(config)
    except BrokerUrlError as exc:
        return _usage_error(f"--mqtt: {exc}")
    except OutputPathError as exc:
        return _usage_error(f"--log {exc}")
    except (ScenarioError, FaultError, FleetKeyError, ValueError) as exc:
        return _usage_error(str(exc))
    try:
        summary = asyncio.run(_run(autopilot))
    except StartupError as exc:
        return _usage_error(str(exc))
    print(dumps_finite({"summary": summary}), flush=True)
    logging.getLogger("sitl_mock").info(
        "stopped: %d packets published, %d could not be published (broker down or unset), %d suppressed "
        "by iot_stop, %d battery swaps", summary["packets_published"], summary["packets_unpublished"],
        summary["packets_suppressed"], summary["battery_swaps"])
    return 0


def _bat1_capacity(value: float | None) -> float | None:
    if value is not None and not (value == -1 or 0 < value <= 100_000):
        raise ValueError(f"--bat1-capacity {value}: expected -1 (unknown) or a capacity in (0, 100000] mAh")
    return value


def _usage_error(message: str) -> int:
    print(f"sitl-mock: error: {message}", file=sys.stderr)
    return EXIT_USAGE


async def _run(autopilot: Autopilot) -> dict[str, object]:
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError):
            loop.add_signal_handler(sig, autopilot.stop)
    return await autopilot.run()
