"""`companion demo`: mock autopilots, brokers, companions and a ground station, flying a few battery cycles.

Each UAV is a mock (a subprocess, through its own command line: `python -m sitl_mock`) and a companion
(here, in this process) with an id (`demo` alone; `uav1`, `uav2`, … in a fleet), a MAVLink port and
a seed of its own, started a couple of seconds after the one before so that they fly the route out
of phase. The ground station is `ground serve` (a subprocess, through its command line: the
companion never imports `ground`) on its embedded defaults (SQLite in the output directory),
printing its dashboard's URL while they fly.

Brokers: the companions report and forward to a ground broker, `--mqtt` or a mosquitto of the demo's
own (`companion.iot.local_broker`; the in-process amqtt broker when mosquitto is not installed). Each
UAV's IoT nodes publish to that same broker when one UAV flies; with several, each UAV's nodes get a
broker of their own, as a UAV's radio hears only its own nodes (all nodes number their packets from 0
on one topic tree, so one broker would hand each companion the others' packets as copies of its own).
The mocks' nodes sign their packets with a fleet key made for the run (`--iot-key-file` of both
sides; docs/mqtt-security.md).

The companions fly the shipped pretrained policy (or, when none is shipped for the scenario, the
exact average-reward optimum, solved here and written as an artifact next to the other outputs).
The mocks fly `--world` (the scenario, unless another world with the same route is named; `--adapt`
learns it in flight) at `--speedup` times the wall clock; the companions read that off the autopilot.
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
import urllib.request
from collections.abc import Callable
from contextlib import AsyncExitStack
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from companion.adapt import AdaptConfig, Learning
from companion.adapt.options import AdaptOptionError, adapt_config, add_adapt_arguments
from companion.adapt.worlds import adaptive_figures, check_same_route, setpoint_gaps, write_updates
from companion.flight.mission import FlightConfig, Mission
from companion.flight.safety import on_stop_signals
from companion.flight.speed_policy import PolicyLoadError, SpeedPolicy
from companion.iot.local_broker import demo_broker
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
MAX_UAVS = 16
STAGGER_S = 2.0


def add_demo(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("demo", help="fly the shipped policy against the mock autopilot, quickly")
    p.add_argument("--scenario", default="paper",
                   help="scenario name or TOML file the companion believes (default paper)")
    p.add_argument("--world", metavar="TRUE.toml",
                   help="the world the mock flies, if not the scenario (same route; p, z, energy may differ)")
    p.add_argument("--policy", metavar="ARTIFACT|fixed:LEVEL",
                   help="policy to fly: an artifact, a table export, or fixed:LEVEL "
                        "(default: the shipped one)")
    p.add_argument("--fly-any-world", action="store_true",
                   help="fly a policy made in another world than the flight world (e.g. the paper's)")
    p.add_argument("--uavs", type=int, default=1, metavar="N",
                   help=f"UAVs flying at once, each with its own mock, id, port, seed (max {MAX_UAVS})")
    p.add_argument("--charges", type=integer(1, 1000), default=2, help="battery cycles to fly (default 2)")
    p.add_argument("--speedup", type=number(0.0, 1000.0, low_open=True), default=10.0,
                   help="the mock's world speed (default 10)")
    p.add_argument("--seed", type=integer(0, 2**63 - 1 - MAX_UAVS), default=0,
                   help="the first mock's seed (IoT draws, charging times)")
    p.add_argument("--mqtt", metavar="URL", help="the ground side's broker instead of the demo's own")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory (default out/demo)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object, last line")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    add_adapt_arguments(p)
    p.set_defaults(run=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    try:
        if not 1 <= args.uavs <= MAX_UAVS:
            raise ValueError(f"--uavs {args.uavs}: fly 1 to {MAX_UAVS} UAVs")
        if args.mqtt is not None:
            BrokerAddress.parse(args.mqtt)
        scenario = load(args.scenario)
        world = load(args.world) if args.world is not None else scenario
        check_same_route(world, scenario)
        adapt = adapt_config(args, seed=args.seed)
        check_writable_dir(args.out)
        if args.policy is None and adapt is not None:
            # The learner's first plan (the believed world's optimum) replaces it before the flight.
            policy = SpeedPolicy(np.zeros((scenario.G, scenario.E + 1), dtype=np.int64), scenario)
        else:
            policy = (SpeedPolicy.from_argument(args.policy, scenario, args.fly_any_world)
                      if args.policy is not None
                      else SpeedPolicy.load(shipped_policy(scenario, args.out), scenario))
    except (ValueError, ScenarioError, PolicyLoadError, OutputPathError, BrokerUrlError, OSError,
            AdaptOptionError) as exc:
        print(f"companion demo: error: {exc}", file=sys.stderr)
        return 2
    summaries, extra = asyncio.run(_demo(args, scenario, policy, world, adapt))
    for uav, summary in summaries.items():
        if len(summaries) > 1:
            print(f"--- {uav}")
        print(table(summary))
    for key, value in extra.items():
        if key not in ("uavs", "setpoint_long_gaps"):
            print(f"{key:<22}  {value}")
    first = next(iter(summaries.values()))
    if args.json:
        print(dumps_finite({**first.to_dict(), **extra}), flush=True)
    return 0 if all(s.outcome == "done" for s in summaries.values()) else 1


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
    solution = solve_average(Model(scenario, "flight"))
    target = out / f"{scenario.name}-exact-average"
    return write_artifact(target, scenario, solution.policy, algorithm="exact-average", objective="average",
                          hyperparameters={}, steps=None, seed=None, world="flight")


def offboard_loss_s(speedup: float) -> float:
    """COM_OF_LOSS_T for a mock running `speedup` times the clock: PX4's 1 s, in wall time.

    The mock counts the timeout in world time, so at speedup 10 PX4's default would give the
    companion's setpoint stream 0.1 s of wall time, which a loaded computer can miss without any
    fault of the companion's; a real vehicle flying in real time gives it 1 s.
    """
    return min(60.0, max(1.0, speedup))


class MockProcess:
    """The mock autopilot, started through its command line; `stop()` returns its summary."""

    def __init__(self, scenario: Scenario, port: int, mqtt: str, speedup: float, seed: int, out: Path,
                 iot_key_file: Path | None = None) -> None:
        self.truth = out / "truth.jsonl"
        self.stderr_path = out / "mock.stderr"
        self.args = [sys.executable, "-m", "sitl_mock", "--scenario", scenario.source,
                     "--speedup", str(speedup), "--seed", str(seed),
                     "--connect", f"udpout://127.0.0.1:{port}", "--mqtt", mqtt, "--log", str(self.truth),
                     "--param", f"COM_OF_LOSS_T={offboard_loss_s(speedup)}"]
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


class GroundProcess:
    """`ground serve` on the embedded defaults (SQLite), started through its command line."""

    def __init__(self, mqtt: str, database: Path, scenario: Scenario, out: Path) -> None:
        for stale in database.parent.glob(f"{database.name}*"):  # a fresh database for each demo
            stale.unlink()
        self.stdout_path = out / "ground.stdout"
        self.stderr_path = out / "ground.stderr"
        self.args = [sys.executable, "-m", "ground", "serve", "--mqtt", mqtt, "--db", f"sqlite:///{database}",
                     "--http", "127.0.0.1:0", "--scenario", scenario.source]
        self.process: subprocess.Popen[bytes] | None = None
        self.url: str | None = None

    def launch(self) -> None:
        with self.stdout_path.open("wb") as out, self.stderr_path.open("wb") as err:
            self.process = subprocess.Popen(self.args, stdout=out, stderr=err)

    async def start(self, within_s: float = 20.0) -> str | None:
        """Launch it and wait for its dashboard's URL (None if it did not come up: the demo flies on)."""
        self.launch()
        assert self.process is not None
        deadline = time.monotonic() + within_s
        while time.monotonic() < deadline and self.process.poll() is None:
            text = self.stdout_path.read_text(errors="replace")
            if "dashboard at " in text:
                self.url = text.split("dashboard at ", 1)[1].split()[0]
                return self.url
            await asyncio.sleep(0.05)
        log.error("ground station did not start (see %s); the flight goes on without it", self.stderr_path)
        return None

    def packets(self) -> int | None:
        """Packets in the ground database, as its API says (None if it cannot be asked)."""
        if self.url is None:
            return None
        try:
            with urllib.request.urlopen(self.url + "api/summary", timeout=5) as response:
                return int(json.load(response)["packets_total"])
        except (OSError, ValueError, KeyError):
            return None

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


@dataclass
class Uav:
    """One UAV of the demo: its id, mock, MAVLink port, output directory and flight."""

    uav_id: str
    out: Path
    port: int
    mock: MockProcess
    services: MqttServices
    mission: Mission | None = None
    mock_summary: dict[str, Any] | None = None


async def _demo(args: argparse.Namespace, scenario: Scenario, policy: SpeedPolicy, world: Scenario,
                adapt: AdaptConfig | None) -> tuple[dict[str, FlightSummary], dict[str, Any]]:
    out: Path = args.out
    started = time.monotonic()
    # One fleet key for the run: every mock's nodes sign with it, every companion checks it.
    key_file = out / "fleet.key"
    key = FleetKey.generate(key_file)
    # The nodes are the world's (the mocks play them), whatever the companions believe of them.
    rules = PacketRules.of(world, key)
    async with AsyncExitStack() as stack:
        async def own_broker(directory: Path) -> str:
            broker = demo_broker(free_port("tcp"), directory)
            await broker.start()
            stack.push_async_callback(broker.stop)
            log.info("demo MQTT broker (%s) at %s", type(broker).__name__, broker.url)
            return broker.url

        ground_mqtt = args.mqtt or await own_broker(out)
        ground = GroundProcess(ground_mqtt, out / "ground.sqlite", scenario, out)
        stack.callback(ground.stop)
        url = await ground.start()
        if url is not None:
            # On stderr, beside the logs: stdout is the summary's, table first, JSON last.
            print(f"ground station dashboard: {url}", file=sys.stderr, flush=True)
        uavs = []
        for i in range(args.uavs):
            uav_out = out if args.uavs == 1 else out / f"uav{i + 1}"
            uav_out.mkdir(parents=True, exist_ok=True)
            store = uav_out / "packets.sqlite"
            store.unlink(missing_ok=True)
            iot_mqtt = ground_mqtt if args.uavs == 1 else await own_broker(uav_out)
            port = free_port("udp")
            mock = MockProcess(world, port, iot_mqtt, args.speedup, args.seed + i, uav_out, key_file)
            stack.callback(mock.stop)
            # One UAV is `demo`, as it always was (its topics: fastorslow/uav/demo/…); a fleet is uav1…uavN.
            uav_id = "demo" if args.uavs == 1 else f"uav{i + 1}"
            services = MqttServices(iot_mqtt, uav_id=uav_id, store=store, ground_mqtt=ground_mqtt,
                                    rules=rules)
            uavs.append(Uav(uav_id, uav_out, port, mock, await stack.enter_async_context(services)))
        missions: list[Mission] = []
        stopped: list[str] = []

        def stop_all(name: str) -> None:
            stopped.append(name)
            for mission in missions:
                mission.stop(name)

        def register(mission: Mission) -> None:
            missions.append(mission)
            if stopped:
                mission.stop(stopped[0])  # a UAV that started after the signal does not take off

        on_stop_signals(stop_all)
        flights = [asyncio.create_task(_fly(uav, i * STAGGER_S, scenario, policy, args.charges, adapt,
                                            register)) for i, uav in enumerate(uavs)]
        summaries = dict(zip([uav.uav_id for uav in uavs], await asyncio.gather(*flights), strict=True))
        # Every stored packet forwarded before the ground is asked what it holds.
        await asyncio.gather(*(_forwarded(uav) for uav in uavs))
        ground_packets = await _ground_holds(ground, sum(s.packets_stored for s in summaries.values()))
    per_uav = {uav.uav_id: {**summaries[uav.uav_id].to_dict(), **_published(uav)} for uav in uavs}
    first = uavs[0]
    mission = first.mission
    assert mission is not None
    extra: dict[str, Any] = {
        **_published(first),
        "wall_s": round(time.monotonic() - started, 1),
        "speedup": args.speedup,
        "policy": mission.policy.source,
        "plot": _plot(scenario, first.mock.truth, first.out / "slots.jsonl", first.out / "flight.png"),
        **touchdown_charges(first.mock.truth),
        "dashboard": url,
        "ground_packets": ground_packets,
        "uavs": per_uav,
    }
    if args.world is not None:
        extra["world"] = world.source
    extra.update(setpoint_gaps(mission.result.stream,
                               mission.learning if isinstance(mission.learning, Learning) else None))
    if isinstance(mission.learning, Learning):
        extra.update(adaptive_figures(world, mission.result.away_slots, mission.learning))
        extra["policy_updates_log"] = str(write_updates(mission.learning, first.out))
    for uav in uavs[1:]:
        per_uav[uav.uav_id]["plot"] = _plot(scenario, uav.mock.truth, uav.out / "slots.jsonl",
                                            uav.out / "flight.png")
        per_uav[uav.uav_id].update(touchdown_charges(uav.mock.truth))
    return summaries, extra


async def _fly(uav: Uav, delay_s: float, scenario: Scenario, policy: SpeedPolicy, charges: int,
               adapt: AdaptConfig | None, register: Callable[[Mission], None]) -> FlightSummary:
    await asyncio.sleep(delay_s)  # out of phase with the UAV before
    config = FlightConfig(scenario=scenario, policy=policy, charges=charges, slot_log=uav.out / "slots.jsonl")
    uav.mock.start()
    uav.mission = await fly_mission(config, f"udpin://0.0.0.0:{uav.port}", uav.services, adapt,
                                    register=register)
    uav.mock_summary = await asyncio.to_thread(uav.mock.stop)
    published = int(uav.mock_summary.get("packets_published", 0))
    # The mock has stopped publishing; let the last packets reach the store.
    await _settle(uav.services, published)
    collector = uav.services.collector
    summary = summarize(scenario, uav.mission.policy, uav.mission.result, collector)
    if summary.outcome == "done" and (collector.stored_count() if collector is not None else 0) < published:
        summary = replace(summary, outcome=PACKETS_LOST)
    uav.services.reporter.event("summary", summary.to_dict())
    return summary


def _published(uav: Uav) -> dict[str, Any]:
    mock = uav.mock_summary or {}
    return {"packets_published": int(mock.get("packets_published", 0)),
            "packets_drawn": int(mock.get("packets_drawn", 0)),
            "packets_unpublished": int(mock.get("packets_unpublished", 0)),
            "battery_swaps": mock.get("battery_swaps")}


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


async def _forwarded(uav: Uav, timeout_s: float = 10.0) -> None:
    """Wait until the forwarder has had every stored packet acknowledged by the ground broker."""
    store = uav.services.store
    deadline = time.monotonic() + timeout_s
    while store is not None and time.monotonic() < deadline:
        if await asyncio.to_thread(store.count_waiting) == 0:
            return
        await asyncio.sleep(0.05)


async def _ground_holds(ground: GroundProcess, stored: int, timeout_s: float = 10.0) -> int | None:
    """Packets in the ground database once it holds what the companions stored (or a while)."""
    deadline = time.monotonic() + timeout_s
    while True:
        held = await asyncio.to_thread(ground.packets)
        if held is None or held >= stored or time.monotonic() > deadline:
            return held
        await asyncio.sleep(0.1)


def _plot(scenario: Scenario, truth: Path, slot_log: Path, target: Path) -> str | None:
    # Imported here: matplotlib takes about 2 s to import, and only the demo plots.
    from companion.report.plot import write_flight_plot

    try:
        return str(write_flight_plot(scenario, truth, slot_log, target))
    except Exception as exc:  # the plot is a by-product: the flight's figures stand without it
        log.error("could not write the flight plot: %s", exc)
        return None
