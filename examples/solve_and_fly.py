"""Solve a scenario exactly, then fly the optimal policy against the mock autopilot.

    python examples/solve_and_fly.py [--scenario tiny] [--slots 4] [--speedup 10] [--out out/example]

The mock runs as a subprocess (`python -m sitl_mock`) and streams MAVLink to a port this script
listens on; the companion connects, takes off, flies `--slots` slots of the route and hands the
vehicle back in HOLD. No broker: the reports go to the log.
"""

from __future__ import annotations

import argparse
import asyncio
import subprocess
import sys
from pathlib import Path

from companion.flight import FlightConfig, SpeedPolicy
from companion.ports import free_port
from companion.run import fly
from policies.artifacts import write_artifact
from policies.exact import exact_figures, solve_average
from policies.world import Model, load


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="tiny")
    parser.add_argument("--slots", type=int, default=4)
    parser.add_argument("--speedup", type=float, default=10.0)
    parser.add_argument("--out", type=Path, default=Path("out/example"))
    args = parser.parse_args(argv)

    # 1. The exact average-reward optimum, written as an artifact (the format every learner writes).
    scenario = load(args.scenario)
    solution = solve_average(Model(scenario))
    artifact = write_artifact(args.out / f"{scenario.name}-exact-average", scenario, solution.policy,
                              algorithm="exact-average", objective="average", hyperparameters={},
                              steps=None, seed=None)
    print(f"optimal gain {exact_figures(scenario, solution.policy).gain:.4f}, artifact {artifact}")

    # 2. The mock autopilot, sending MAVLink to a port we listen on.
    port = free_port("udp")
    mock = subprocess.Popen([sys.executable, "-m", "sitl_mock", "--scenario", scenario.source,
                             "--speedup", str(args.speedup), "--connect", f"udpout://127.0.0.1:{port}"],
                            stdout=subprocess.DEVNULL)
    try:
        # 3. The companion flies the artifact (read back, so it is checked for this scenario).
        config = FlightConfig(scenario=scenario, policy=SpeedPolicy.load(artifact, scenario),
                              max_slots=args.slots)
        summary = asyncio.run(fly(config, f"udpin://0.0.0.0:{port}", mqtt=None, uav_id="example",
                                  store=args.out / "packets.sqlite"))
    finally:
        mock.terminate()
        mock.wait(timeout=10)
    print(f"outcome {summary.outcome}: {summary.route_slots} route slots flown")
    return 0 if summary.outcome == "done" else 1


if __name__ == "__main__":
    sys.exit(main())
