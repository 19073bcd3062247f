"""The companion's figures: decision latency, setpoint rate and jitter, CPU and memory while flying.

    .venv/bin/python bench/companion_latency.py            # everything (about 3 minutes)
    .venv/bin/python bench/companion_latency.py --quick    # fewer and shorter runs

Goals (issue 5): decision p99 < 1 ms; setpoints ≥ 20 Hz with no gap > 100 ms; < 15 % of one core.

1. Decision latency, in process: the table lookup the companion flies (`SpeedPolicy.speed_level`),
   the whole decision (telemetry → `StateMapper.read` → lookup → the slot's guidance plan), and, for
   comparison, a D3QL network forward pass for one state (torch, CPU, one thread, the default width).
   Each call is timed alone (perf_counter_ns); median and 99th percentile over all calls of all runs.
2. Flying: the mock autopilot (`python -m sitl_mock`) and the companion (`python -m companion fly`)
   as processes, at the mock's speedup 1 (real time) and 10 (the demo). The companion's setpoint
   figures come from its own summary (every setpoint's send time); its CPU time and RSS from psutil,
   over the slots it flew (from its first decision to its exit).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import psutil

from companion.flight.guidance import Guidance, SlotPlan
from companion.flight.speed_policy import SpeedPolicy
from companion.flight.state_mapping import StateMapper
from companion.ports import free_port
from companion.vehicle.interface import FlightMode, Telemetry
from policies.artifacts.artifact import write_artifact
from policies.exact.solver import solve_average
from policies.world.model import Model
from policies.world.scenario import Scenario, load


def percentiles(samples_ns: list[int]) -> tuple[float, float]:
    """(median, p99) in microseconds."""
    a = np.asarray(samples_ns, dtype=np.float64) / 1000.0
    return float(np.median(a)), float(np.percentile(a, 99))


def bench_decisions(scenario: Scenario, runs: int, calls: int) -> dict[str, tuple[float, float]]:
    policy = SpeedPolicy(solve_average(Model(scenario)).policy, scenario)
    mapper = StateMapper(scenario)
    guidance = Guidance(scenario)
    rng = np.random.default_rng(0)
    route = guidance.route
    lookups: list[int] = []
    decisions: list[int] = []
    for _ in range(runs):
        gs = rng.integers(0, scenario.G, calls)
        es = rng.integers(1, scenario.E + 1, calls)
        for g, e in zip(gs.tolist(), es.tolist(), strict=True):
            t0 = time.perf_counter_ns()
            policy.speed_level(g, e)
            lookups.append(time.perf_counter_ns() - t0)
        for i in range(calls // 10):
            along = (i * 0.37) % route.length_m
            north, east = route.point_at(along)
            fraction = 0.3 + 0.7 * ((i * 0.013) % 1.0)
            t = Telemetry(autopilot_time_s=i * 0.05, north_m=north, east_m=east,
                          down_m=-scenario.flight.altitude_m, velocity_north_mps=5.0, velocity_east_mps=0.0,
                          velocity_down_mps=0.0, battery_fraction=fraction, battery_resolution=2e-4,
                          flight_mode=FlightMode.OFFBOARD, armed=True, in_air=True,
                          received_wall_s=time.monotonic())
            t0 = time.perf_counter_ns()
            state = mapper.read(t, time.monotonic()).state
            assert state is not None
            level = policy.speed_level(state.global_location, max(state.energy, 1))
            SlotPlan(i * 1.0, route.location_centre_along_m(state.global_location),
                     scenario.uav.speeds_mps[level], scenario.uav.slot_s)
            decisions.append(time.perf_counter_ns() - t0)
    out = {"table lookup": percentiles(lookups), "whole decision (table)": percentiles(decisions)}
    try:
        import torch

        from policies.learn.d3ql import DuelingQNetwork, normalised_inputs
    except ImportError as exc:
        print(f"torch figures skipped: {exc}", file=sys.stderr)
        return out
    torch.set_num_threads(1)
    network = DuelingQNetwork(scenario.A, 128).eval()
    forwards: list[int] = []
    with torch.no_grad():
        for _ in range(runs):
            for i in range(calls // 10):
                g, e = i % scenario.G, 1 + i % scenario.E
                t0 = time.perf_counter_ns()
                x = torch.from_numpy(normalised_inputs(scenario, np.array([g // scenario.L]),
                                                       np.array([g % scenario.L]), np.array([e])))
                int(network(x).argmax(dim=1).item())
                forwards.append(time.perf_counter_ns() - t0)
    out["torch forward, one state"] = percentiles(forwards)
    return out


@dataclass(frozen=True)
class FlightFigures:
    speedup: float
    slots: int
    setpoint_hz: float
    max_gap_ms: float
    jitter_ms: float
    cpu_percent: float
    rss_mb: float


def fly_once(scenario_name: str, policy: Path, speedup: float, slots: int, work: Path) -> FlightFigures:
    port = free_port("udp")
    slot_log = work / f"slots-{speedup:g}-{time.monotonic_ns()}.jsonl"
    companion = subprocess.Popen(
        [sys.executable, "-m", "companion", "fly", "--connect", f"udpin://0.0.0.0:{port}",
         "--scenario", scenario_name, "--policy", str(policy), "--slots", str(slots),
         "--slot-log", str(slot_log), "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    mock = subprocess.Popen(
        [sys.executable, "-m", "sitl_mock", "--scenario", scenario_name, "--speedup", str(speedup),
         "--connect", f"udpout://127.0.0.1:{port}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        watched = psutil.Process(companion.pid)
        while not (slot_log.exists() and slot_log.stat().st_size > 0):
            if companion.poll() is not None:
                raise RuntimeError("the companion ended before its first slot")
            time.sleep(0.02)
        cpu0, wall0 = watched.cpu_times(), time.monotonic()
        rss = 0
        cpu1, wall1 = cpu0, wall0
        while companion.poll() is None:
            try:
                rss = max(rss, watched.memory_info().rss)
                cpu1, wall1 = watched.cpu_times(), time.monotonic()
            except psutil.NoSuchProcess:
                break
            time.sleep(0.05)
        out, _ = companion.communicate(timeout=30)
    finally:
        mock.terminate()
        mock.wait(10)
    summary = json.loads(out.strip().splitlines()[-1])
    busy = (cpu1.user + cpu1.system) - (cpu0.user + cpu0.system)
    return FlightFigures(speedup, summary["slots"], summary["setpoint_hz"], summary["setpoint_max_gap_ms"],
                         summary["setpoint_jitter_ms"], 100.0 * busy / max(wall1 - wall0, 1e-9), rss / 2**20)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer and shorter runs")
    parser.add_argument("--only", choices=["decisions", "flying"], help="one part only")
    args = parser.parse_args()
    runs = 2 if args.quick else 5
    if args.only != "flying":
        print_decisions(runs, args.quick)
    if args.only != "decisions":
        print_flying(args.quick)
    return 0


def print_decisions(runs: int, quick: bool) -> None:
    print("## Decision latency (µs, median / p99 over all calls)")
    for scenario_name in ("tiny", "paper"):
        figures = bench_decisions(load(scenario_name), runs, 20_000 if quick else 100_000)
        for what, (median, p99) in figures.items():
            print(f"{scenario_name:6} {what:28} median {median:8.2f}   p99 {p99:8.2f}", flush=True)


def print_flying(quick: bool) -> None:
    print("\n## Flying (the companion process; mock and companion as processes)")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        plans = [("tiny", 1.0, 20 if quick else 40), ("paper", 10.0, 100 if quick else 200)]
        for scenario_name, speedup, slots in plans:
            scenario = load(scenario_name)
            policy = write_artifact(work / f"{scenario_name}-policy", scenario,
                                    solve_average(Model(scenario)).policy, algorithm="exact-average",
                                    objective="average", hyperparameters={}, steps=None, seed=None)
            repeats = 2 if quick else 3
            results = [fly_once(scenario_name, policy, speedup, slots, work) for _ in range(repeats)]
            for r in results:
                print(f"{scenario_name:6} speedup {r.speedup:4g}  slots {r.slots:4d}"
                      f"  setpoints {r.setpoint_hz:6.1f} Hz"
                      f"  max gap {r.max_gap_ms:6.1f} ms  jitter {r.jitter_ms:5.2f} ms"
                      f"  CPU {r.cpu_percent:5.1f} % of a core  RSS {r.rss_mb:6.1f} MB", flush=True)
            print(f"{scenario_name:6} speedup {speedup:4g}  median: setpoints "
                  f"{statistics.median(r.setpoint_hz for r in results):.1f} Hz, max gap "
                  f"{max(r.max_gap_ms for r in results):.1f} ms, CPU "
                  f"{statistics.median(r.cpu_percent for r in results):.1f} %, RSS "
                  f"{statistics.median(r.rss_mb for r in results):.0f} MB", flush=True)


if __name__ == "__main__":
    sys.exit(main())
