"""`companion demo`: the mock autopilot, a broker and the companion, flying a few battery cycles.

The mock runs as a subprocess through its own command line (`python -m sitl_mock`), the broker inside
this process (amqtt, `companion.iot.embedded_broker`) unless `--mqtt` names one, and the companion flies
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
from companion.ports import free_port
from companion.report.summary import FlightSummary, summarize, table
from companion.run import fly_mission
from companion.services import MqttServices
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
    p.add_argument("--charges", type=int, default=2, help="battery cycles to fly (default 2)")
    p.add_argument("--speedup", type=float, default=10.0, help="the mock's world speed (default 10)")
    p.add_argument("--seed", type=int, default=0, help="the mock's seed (IoT draws, charging times)")
    p.add_argument("--mqtt", metavar="URL", help="use this broker instead of the embedded one")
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
        args.out.mkdir(parents=True, exist_ok=True)
        if args.policy is None and adapt is not None:
            # The learner's first plan (the believed world's optimum) replaces it before the flight.
            policy = SpeedPolicy(np.zeros((scenario.G, scenario.E + 1), dtype=np.int64), scenario)
        else:
            policy = (SpeedPolicy.from_argument(args.policy, scenario) if args.policy is not None
                      else SpeedPolicy.load(shipped_policy(scenario, args.out), scenario))
    except (ScenarioError, PolicyLoadError, OSError, AdaptOptionError) as exc:
        print(f"companion demo: error: {exc}", file=sys.stderr)
        return 2
    summary, extra = asyncio.run(_demo(args, scenario, policy, world, adapt))
    print(table(summary))
    for key, value in extra.items():
        print(f"{key:<22}  {value}")
    if args.json:
        print(json.dumps({**summary.to_dict(), **extra}), flush=True)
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

    def __init__(self, scenario: Scenario, port: int, mqtt: str, speedup: float, seed: int, out: Path
                 ) -> None:
        self.truth = out / "truth.jsonl"
        self.stderr_path = out / "mock.stderr"
        self.args = [sys.executable, "-m", "sitl_mock", "--scenario", scenario.source,
                     "--speedup", str(speedup), "--seed", str(seed),
                     "--connect", f"udpout://127.0.0.1:{port}", "--mqtt", mqtt, "--log", str(self.truth)]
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
    from companion.iot.embedded_broker import EmbeddedBroker

    out: Path = args.out
    broker: EmbeddedBroker | None = None
    mqtt = args.mqtt
    if mqtt is None:
        broker = EmbeddedBroker(free_port("tcp"))
        await broker.start()
        mqtt = broker.url
        log.info("embedded MQTT broker at %s", mqtt)
    store = out / "packets.sqlite"
    store.unlink(missing_ok=True)
    slot_log = out / "slots.jsonl"
    config = FlightConfig(scenario=scenario, policy=policy, charges=args.charges, slot_log=slot_log)
    port = free_port("udp")
    mock = MockProcess(world, port, mqtt, args.speedup, args.seed, out)
    started = time.monotonic()
    try:
        async with MqttServices(mqtt, uav_id="demo", store=store) as iot:
            mock.start()
            mission = await fly_mission(config, f"udpin://0.0.0.0:{port}", iot, adapt)
            mock_summary = await asyncio.to_thread(mock.stop)
            # The mock has stopped publishing; let the last packets reach the store.
            await _settle(iot, int(mock_summary.get("packets_published", 0)))
            summary = summarize(scenario, mission.policy, mission.result, iot.collector)
    finally:
        mock.stop()
        if broker is not None:
            await broker.stop()
    extra: dict[str, Any] = {
        "packets_published": int(mock_summary.get("packets_published", 0)),
        "packets_drawn": int(mock_summary.get("packets_drawn", 0)),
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
    return replace(summary), extra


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


async def _settle(iot: MqttServices, published: int, timeout_s: float = 5.0) -> None:
    """Wait until the store holds what the mock published (or a while)."""
    deadline = time.monotonic() + timeout_s
    while iot.collector is not None and time.monotonic() < deadline:
        if iot.collector.stored_count() >= published:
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
