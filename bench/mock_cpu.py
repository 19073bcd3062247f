"""How much CPU the mock autopilot uses, and how fast its world can run with MAVSDK flying offboard.

For each speedup K the mock runs as a subprocess (`python -m sitl_mock --scenario paper`) with
MAVSDK 4 in this process as the companion: connect, arm, take off to 3 m, then fly an offboard
velocity setpoint at speed level 0 for `--steady` wall seconds. The mock's CPU (user + system,
psutil) is measured over that steady phase and over an idle phase (no client connected). A run
passes when MAVSDK stayed connected, the vehicle stayed in OFFBOARD (no `offboard_lost` in the
ground-truth log) and the distance flown matches v·(world time) within 10 %. Prints medians.

    .venv/bin/python bench/mock_cpu.py [--speedups 1,2,5,10,15,20,30] [--runs 3] [--steady 6]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import psutil

os.environ.setdefault("MAVLINK20", "1")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from companion.ports import free_port

SPEED = 5.0  # paper's speed level 0


@dataclass(frozen=True)
class Run:
    speedup: float
    idle_cpu: float
    flight_cpu: float
    ok: bool
    why: str


def cpu_seconds(p: psutil.Process) -> float:
    t = p.cpu_times()
    return float(t.user + t.system)


async def reach_height(tel: TelemetryAsync, height_m: float) -> None:
    async for position in tel.subscribe_position():
        if position.relative_altitude_m > height_m:  # NaN (no fix yet) compares False
            return


async def one_run(speedup: float, steady_s: float, idle_s: float, workdir: Path,
                  offboard_loss_s: float | None) -> Run:
    port = free_port("udp")
    log = workdir / f"truth-{speedup:g}-{port}.jsonl"
    command = [sys.executable, "-m", "sitl_mock", "--scenario", "paper", "--speedup", str(speedup),
               "--connect", f"udpout://127.0.0.1:{port}", "--log", str(log)]
    # The mock outlives this coroutine's awaits; a blocking Popen (no pipes) is what the bench wants.
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # noqa: ASYNC220
    ps = psutil.Process(proc.pid)
    try:
        await asyncio.sleep(1.5)  # start-up (imports) is not the steady cost
        c0, t0 = cpu_seconds(ps), time.monotonic()
        await asyncio.sleep(idle_s)
        idle = (cpu_seconds(ps) - c0) / (time.monotonic() - t0)

        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            await mavsdk.add_any_connection(f"udpin://0.0.0.0:{port}")
            system = await mavsdk.first_autopilot(10.0)
            if system is None:
                return Run(speedup, idle, float("nan"), False, "no autopilot")
            tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            await action.set_takeoff_altitude(3.0)
            if offboard_loss_s is not None:
                await ParamAsync(system).set_param_float("COM_OF_LOSS_T", offboard_loss_s)
            await action.arm()
            await action.takeoff()
            try:
                await asyncio.wait_for(reach_height(tel, 2.7), 30)
            except TimeoutError:
                return Run(speedup, idle, float("nan"), False, "takeoff timed out")
            await offboard.set_velocity_ned(VelocityNedYaw(SPEED, 0.0, 0.0, 0.0))
            await offboard.start()
            await asyncio.sleep(1.0)  # accelerate
            n0 = (await tel.position_velocity_ned()).position.north_m
            c0, t0 = cpu_seconds(ps), time.monotonic()
            disconnected = False
            while time.monotonic() - t0 < steady_s:
                await asyncio.sleep(0.1)
                disconnected |= not await system.is_connected()
            wall = time.monotonic() - t0
            cpu = (cpu_seconds(ps) - c0) / wall
            n1 = (await tel.position_velocity_ned()).position.north_m
            mode = await tel.flight_mode()
        finally:
            mavsdk.destroy()
    finally:
        proc.terminate()
        proc.wait(10)
    events = [json.loads(line) for line in log.read_text().splitlines() if '"kind":"event"' in line]
    lost = [e for e in events if e["event"] == "offboard_lost"]
    expected = SPEED * wall * speedup
    distance_ok = abs((n1 - n0) - expected) <= 0.1 * expected
    why = ("disconnected" if disconnected else f"offboard lost ({len(lost)}x)" if lost
           else f"mode {mode}" if mode != FlightMode.OFFBOARD
           else f"distance {n1 - n0:.1f} m, expected {expected:.1f} m" if not distance_ok else "ok")
    return Run(speedup, idle, cpu, why == "ok", why)


async def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speedups", default="1,2,5,10,15,20,30")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--steady", type=float, default=6.0, help="wall seconds of steady offboard flight")
    ap.add_argument("--idle", type=float, default=3.0, help="wall seconds measured with no client")
    ap.add_argument("--com-of-loss-t", type=float, metavar="S",
                    help="set the mock's COM_OF_LOSS_T (world s) before flying; default: PX4's 1.0 s")
    args = ap.parse_args()
    speedups = [float(k) for k in args.speedups.split(",")]
    print(f"mock CPU, % of one core (median of {args.runs} runs; host has {psutil.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f}); COM_OF_LOSS_T {args.com_of_loss_t or 1.0} s")
    print(f"{'speedup':>8} {'idle %':>8} {'offboard %':>11} {'passed':>7}  notes")
    best = None
    tmp = tempfile.mkdtemp(prefix="mock-cpu-")
    failures = 0
    for i, k in enumerate(speedups):
        runs = [await one_run(k, args.steady, args.idle, Path(tmp), args.com_of_loss_t)
                for _ in range(args.runs)]
        idle = statistics.median(r.idle_cpu for r in runs) * 100
        flying = statistics.median(r.flight_cpu for r in runs) * 100
        passed = sum(r.ok for r in runs)
        notes = "; ".join(sorted({r.why for r in runs}))
        print(f"{k:>8g} {idle:>8.1f} {flying:>11.1f} {passed:>4}/{len(runs)}  {notes}", flush=True)
        failures += len(runs) - passed
        # The highest K such that it and every lower K tried passed in every run.
        if passed == len(runs) and (i == 0 or best == speedups[i - 1]):
            best = k
    print(f"highest speedup with MAVSDK connected and offboard holding in every run: "
          f"{best if best is not None else 'none'}")
    if failures:
        print(f"ground-truth logs of the runs kept in {tmp}")
    else:
        shutil.rmtree(tmp)


if __name__ == "__main__":
    asyncio.run(main())
