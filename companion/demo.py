"""`companion demo`: the mock autopilot, a broker and the companion, flying a few battery cycles.

The mock runs as a subprocess through its own command line (`python -m sitl_mock`), the broker is a
mosquitto of the demo's own (`companion.iot.local_broker`; the in-process amqtt broker when mosquitto is
not installed) unless `--mqtt` names one, the mock's nodes sign their packets with a fleet key made
for the run (`--iot-key-file` of both sides; docs/mqtt-security.md), and the companion flies
the shipped pretrained policy (or, when none is shipped for the scenario, the exact average-reward
optimum, solved here and written as an artifact next to the other outputs). The mock's world runs
`--speedup` times the wall clock; the companion reads that off the autopilot's clock.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib
import json
import logging
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from companion.adapt import AdaptConfig, Learning
from companion.adapt.options import AdaptOptionError, adapt_config, add_adapt_arguments
from companion.adapt.worlds import adaptive_figures, check_same_route, write_updates
from companion.flight.mission import FlightConfig
from companion.flight.speed_policy import PolicyLoadError, SpeedPolicy
from companion.iot.local_broker import DemoBroker, demo_broker
from companion.iot.packet_check import PacketRules
from companion.ports import free_port
from companion.report.summary import PACKETS_LOST, FlightSummary, summarize, table
from companion.run import fly_mission
from companion.services import MqttServices
from mqtt_link import BrokerAddress, BrokerUrlError, FleetKey
from policies.commands.options import integer, number
from policies.io import OutputPathError, check_writable_dir, dumps_finite
from policies.world.scenario import Scenario, ScenarioError, load

log = logging.getLogger(__name__)


def add_demo(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("demo", help="fly the shipped policy against the mock autopilot, quickly")
    p.add_argument("--scenario", default="paper",
                   help="scenario name or TOML file the companion believes (default paper)")
    p.add_argument("--world", metavar="TRUE.toml",
                   help="the world the mock flies, if not the scenario (same route; p, z, energy may differ)")
    p.add_argument("--policy", metavar="ARTIFACT|fixed:LEVEL",
                   help="policy to fly: an artifact, a table export, or fixed:LEVEL "
                        "(default: the shipped one)")
    p.add_argument("--charges", type=integer(1, 1000), default=2, help="battery cycles to fly (default 2)")
    p.add_argument("--speedup", type=number(0.0, 1000.0, low_open=True), default=10.0,
                   help="the mock's world speed (default 10)")
    p.add_argument("--seed", type=integer(0, 2**63 - 1), default=0,
                   help="the mock's seed (IoT draws, charging times)")
    p.add_argument("--mqtt", metavar="URL", help="use this broker instead of the demo's own")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory (default out/demo)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object, last line")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    add_adapt_arguments(p)
    p.set_defaults(run=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    try:
        scenario = load(args.scenario)
        world = load(args.world) if args.world is not None else scenario
        check_same_route(world, scenario)
        adapt = adapt_config(args, seed=args.seed)
        check_writable_dir(args.out)
        if args.mqtt is not None:
            BrokerAddress.parse(args.mqtt)
        if args.policy is None and adapt is not None:
            # The learner's first plan (the believed world's optimum) replaces it before the flight.
            policy = SpeedPolicy(np.zeros((scenario.G, scenario.E + 1), dtype=np.int64), scenario)
        else:
            policy = (SpeedPolicy.from_argument(args.policy, scenario) if args.policy is not None
                      else SpeedPolicy.load(shipped_policy(scenario, args.out), scenario))
    except (ScenarioError, PolicyLoadError, OutputPathError, BrokerUrlError, OSError,
            AdaptOptionError) as exc:
        print(f"companion demo: error: {exc}", file=sys.stderr)
        return 2
    summary, extra = asyncio.run(_demo(args, scenario, policy, world, adapt))
    print(table(summary))
    for key, value in extra.items():
        print(f"{key:<22}  {value}")
    if args.json:
        print(dumps_finite({**summary.to_dict(), **extra}), flush=True)
    return 0 if summary.outcome == "done" else 1


def shipped_policy(scenario: Scenario, out: Path) -> Path:
    """The pretrained policy shipped for this scenario, else the exact average-reward optimum."""
    try:
        pretrained = importlib.import_module("policies.pretrained")
        path = Path(pretrained.path(scenario.name))
        if path.exists():
            return path
        log.warning("no pretrained policy at %s", path)
    except (ImportError, AttributeError, FileNotFoundError, KeyError, ValueError) as exc:
        log.warning("no pretrained policy for %s (%s)", scenario.name, exc)
    from policies.artifacts.artifact import write_artifact
    from policies.exact.solver import solve_average
    from policies.world.model import Model

    log.warning("flying the exact average-reward optimum instead")
    solution = solve_average(Model(scenario))
    target = out / f"{scenario.name}-exact-average"
    return write_artifact(target, scenario, solution.policy, algorithm="exact-average", objective="average",
                          hyperparameters={}, steps=None, seed=None)


class MockProcess:
    """The mock autopilot, started through its command line; `stop()` returns its summary."""

    def __init__(self, scenario: Scenario, port: int, mqtt: str, speedup: float, seed: int, out: Path,
                 iot_key_file: Path | None = None) -> None:
        self.truth = out / "truth.jsonl"
        self.stderr_path = out / "mock.stderr"
        self.args = [sys.executable, "-m", "sitl_mock", "--scenario", scenario.source,
                     "--speedup", str(speedup), "--seed", str(seed),
                     "--connect", f"udpout://127.0.0.1:{port}", "--mqtt", mqtt, "--log", str(self.truth)]
        if iot_key_file is not None:
            self.args += ["--iot-key-file", str(iot_key_file)]
        self.process: subprocess.Popen[str] | None = None

    def start(self) -> None:
        with self.stderr_path.open("w") as err:
            self.process = subprocess.Popen(self.args, stdout=subprocess.PIPE, stderr=err, text=True)

    def stop(self, timeout_s: float = 10.0) -> dict[str, Any]:
        if self.process is None:
            return {}
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            out, _ = self.process.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            out, _ = self.process.communicate()
        for line in reversed(out.splitlines()):
            with contextlib.suppress(ValueError):
                document = json.loads(line)
                if isinstance(document, dict) and "summary" in document:
                    summary: dict[str, Any] = document["summary"]
                    return summary
        return {}


async def _demo(args: argparse.Namespace, scenario: Scenario, policy: SpeedPolicy, world: Scenario,
                adapt: AdaptConfig | None) -> tuple[FlightSummary, dict[str, Any]]:
    # Imported here, not at the top: amqtt takes ~0.4 s to import, and `companion fly` (which shares
    # the command line with the demo) never needs it.
    out: Path = args.out
    broker: DemoBroker | None = None
    mqtt = args.mqtt
    if mqtt is None:
        broker = demo_broker(free_port("tcp"), out)
        await broker.start()
        mqtt = broker.url
        log.info("demo MQTT broker (%s) at %s", type(broker).__name__, mqtt)
    store = out / "packets.sqlite"
    store.unlink(missing_ok=True)
    key_file = out / "fleet.key"
    key = FleetKey.generate(key_file)
    slot_log = out / "slots.jsonl"
    config = FlightConfig(scenario=scenario, policy=policy, charges=args.charges, slot_log=slot_log)
    port = free_port("udp")
    mock = MockProcess(world, port, mqtt, args.speedup, args.seed, out, key_file)
    started = time.monotonic()
    # The nodes are the world's (the mock plays them), whatever the companion believes of them.
    rules = PacketRules.of(world, key)
    try:
        async with MqttServices(mqtt, uav_id="demo", store=store, rules=rules) as iot:
            mock.start()
            mission = await fly_mission(config, f"udpin://0.0.0.0:{port}", iot, adapt)
            mock_summary = await asyncio.to_thread(mock.stop)
            published = int(mock_summary.get("packets_published", 0))
            # The mock has stopped publishing; let the last packets reach the store.
            await _settle(iot, published)
            summary = summarize(scenario, mission.policy, mission.result, iot.collector)
            stored = iot.collector.stored_count() if iot.collector is not None else 0
    finally:
        mock.stop()
        if broker is not None:
            await broker.stop()
    if summary.outcome == "done" and stored < published:
        summary = replace(summary, outcome=PACKETS_LOST)
    extra: dict[str, Any] = {
        "packets_published": published,
        "packets_drawn": int(mock_summary.get("packets_drawn", 0)),
        "packets_unpublished": int(mock_summary.get("packets_unpublished", 0)),
        "battery_swaps": mock_summary.get("battery_swaps"),
        "wall_s": round(time.monotonic() - started, 1),
        "speedup": args.speedup,
        "policy": mission.policy.source,
        "plot": _plot(scenario, mock.truth, slot_log, out / "flight.png"),
        **touchdown_charges(mock.truth),
    }
    if args.world is not None:
        extra["world"] = world.source
    if isinstance(mission.learning, Learning):
        extra.update(adaptive_figures(world, mission.result.away_slots, mission.learning))
        extra["policy_updates_log"] = str(write_updates(mission.learning, out))
    return summary, extra


def touchdown_charges(truth: Path) -> dict[str, Any]:
    """The true charge at each touchdown (the mock's ground truth), and the least of them: each battery
    swap must land with PX4's LOW threshold (BAT_LOW_THR, 15 %) still unused."""
    charges = []
    if truth.exists():
        for line in truth.read_text().splitlines():
            with contextlib.suppress(ValueError):
                record = json.loads(line)
                if record.get("kind") == "event" and record.get("event") == "landed" and "battery" in record:
                    charges.append(float(record["battery"]))
    return {"touchdown_charges": charges, "touchdown_charge_min": min(charges) if charges else None}


async def _settle(iot: MqttServices, published: int, stall_s: float = 10.0, longest_s: float = 600.0) -> None:
    """Wait until the store holds what the mock published: as long as the collector makes progress
    (a big world's backlog takes a while to store), but not past `stall_s` without any."""
    collector = iot.collector
    if collector is None:
        return
    loop = asyncio.get_running_loop()
    end = loop.time() + longest_s
    seen, last_progress = -1, loop.time()
    # A short poll over counters, once, at the end of the demo.
    while collector.stored_count() + collector.quarantined_count() < published:
        now = loop.time()
        done = collector.stored_count() + collector.quarantined_count()
        if done != seen:
            seen, last_progress = done, now
        if now - last_progress > stall_s or now > end:
            log.warning("the store holds %d of the %d packets published", collector.stored_count(), published)
            return
        await asyncio.sleep(0.05)


def _plot(scenario: Scenario, truth: Path, slot_log: Path, target: Path) -> str | None:
    # Imported here: matplotlib takes about 2 s to import, and only the demo plots.
    from companion.report.plot import write_flight_plot

    try:
        return str(write_flight_plot(scenario, truth, slot_log, target))
    except Exception as exc:  # the plot is a by-product: the flight's figures stand without it
        log.error("could not write the flight plot: %s", exc)
        return None
