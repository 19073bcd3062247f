"""`sitl-mock`: run the mock PX4 autopilot for a scenario."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import signal
import sys
from pathlib import Path

from policies.world.scenario import ScenarioError, load
from sitl_mock.autopilot import DEFAULT_OVER_ROUTE_M, Autopilot, MockConfig
from sitl_mock.faults import FaultError, parse_schedule_entry
from sitl_mock.flight import Px4Behaviour


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sitl-mock", description=__doc__,
        epilog="See docs/sitl_mock.md for the behaviour, the faults and the log schema.")
    p.add_argument("--scenario", required=True, help="scenario name (paper, tiny) or TOML file")
    p.add_argument("--connect", action="append", metavar="URL",
                   help="MAVLink link, udpout://HOST:PORT or udpin://HOST:PORT; repeatable "
                        "(default udpout://127.0.0.1:14540)")
    p.add_argument("--mqtt", metavar="URL", help="broker for the IoT packets, mqtt://HOST[:PORT]")
    p.add_argument("--speedup", type=float, default=1.0, metavar="K", help="world runs K× the wall clock")
    p.add_argument("--seed", type=int, default=0, help="seed of the IoT draws and charging times")
    p.add_argument("--log", type=Path, metavar="FILE", help="ground-truth JSON-lines log")
    p.add_argument("--fault", action="append", default=[], metavar="AT:KIND[:NAME=VALUE,...]",
                   help="schedule a fault at world time AT s, e.g. 30:link_drop:duration_s=5; repeatable")
    p.add_argument("--control-port", type=int, metavar="PORT",
                   help="UDP JSON control channel on 127.0.0.1:PORT (0: any free port, printed)")
    p.add_argument("--over-route-m", type=float, default=DEFAULT_OVER_ROUTE_M,
                   help="cross-track distance within which the UAV counts as over the route (m)")
    p.add_argument("--start", choices=["station", "route"], default="station",
                   help="where the vehicle boots on the ground (home): the station or the first route corner")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S world seconds")
    p.add_argument("--local-origin", choices=["boot", "scenario"], default="scenario",
                   help="LOCAL_POSITION_NED's origin: where the vehicle boots, as EKF2 sets it (default), "
                        "or the scenario's frame")
    p.add_argument("--mode-after-disarm", choices=["px4", "stay"], default="stay",
                   help="px4: after disarming, back to the last user-chosen mode that allows arming "
                        "(UserModeIntention); stay: keep LAND/RTL")
    p.add_argument("--rc", choices=["present", "absent"], default="present",
                   help="an RC transmitter is connected (absent: offboard loss falls back to NAV_RCL_ACT)")
    p.add_argument("--bat1-capacity", type=float, metavar="MAH",
                   help="BAT1_CAPACITY as configured (default: the true 5000 mAh; -1: unknown, as PX4 ships)")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, stream=sys.stderr,
                        format="sitl-mock: %(message)s")
    try:
        if not args.speedup > 0 or args.speedup > 1000:
            raise ValueError(f"--speedup {args.speedup}: expected a number in (0, 1000]")
        scenario = load(args.scenario)
        faults = tuple(parse_schedule_entry(f) for f in args.fault)
        config = MockConfig(scenario=scenario, connect=tuple(args.connect or ["udpout://127.0.0.1:14540"]),
                            mqtt=args.mqtt, speedup=args.speedup, seed=args.seed, log_path=args.log,
                            faults=faults, control_port=args.control_port, over_route_m=args.over_route_m,
                            duration_s=args.duration, start=args.start,
                            bat1_capacity_mah=_bat1_capacity(args.bat1_capacity),
                            local_origin=args.local_origin,
                            behaviour=Px4Behaviour(mode_after_disarm=args.mode_after_disarm == "px4",
                                                   rc=args.rc == "present"))
        autopilot = Autopilot(config)
    except (ScenarioError, FaultError, ValueError) as exc:
        print(f"sitl-mock: error: {exc}", file=sys.stderr)
        return 2
    summary = asyncio.run(_run(autopilot))
    print(json.dumps({"summary": summary}), flush=True)
    logging.getLogger("sitl_mock").info(
        "stopped: %d packets published, %d could not be published (broker down or unset), %d suppressed "
        "by iot_stop, %d battery swaps", summary["packets_published"], summary["packets_unpublished"],
        summary["packets_suppressed"], summary["battery_swaps"])
    return 0


def _bat1_capacity(value: float | None) -> float | None:
    if value is not None and not (value == -1 or 0 < value <= 100_000):
        raise ValueError(f"--bat1-capacity {value}: expected -1 (unknown) or a capacity in (0, 100000] mAh")
    return value


async def _run(autopilot: Autopilot) -> dict[str, object]:
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError):
            loop.add_signal_handler(sig, autopilot.stop)
    return await autopilot.run()
