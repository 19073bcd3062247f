"""What a re-plan costs the companion: CPU per re-plan, and how late the event loop's timers fire
while one runs in a worker thread (the setpoint stream lives in that loop).

    python bench/replan_cost.py --scenario paper --runs 7

A re-plan here is what `companion.adapt.Learning` runs at each charge: `policies.adapt.replan` in
the world the companion flies (`--world`, flight by default), on a snapshot of an estimator fed the
route slots and packets of one battery cycle of the model world (`ModelFlight`, the paper's world:
its charge records are left out, so that the swap time stays the prior's), from a prior with the
rates rotated. Printed: the re-plan's thread CPU and wall time (median and max over runs); the lag of a
timer asked to fire every 4 ms (the stream's period at 250 Hz wall), median / p99 / max, first
with no re-plan, then with re-plans back to back in the companion's worker process
(`companion.adapt.worker`, what flights use) and, for comparison, in a worker thread.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import time

from companion.adapt.worker import ReplanWorker
from policies.adapt import ModelFlight, replan, rotated_rates, solve_optimum
from policies.estimate import FlightEstimator
from policies.world.model import PAPER, WORLDS, World
from policies.world.scenario import load

PERIOD_S = 0.004


async def timer_lags(duration_s: float) -> list[float]:
    lags = []
    end = time.perf_counter() + duration_s
    while time.perf_counter() < end:
        asked = time.perf_counter()
        await asyncio.sleep(PERIOD_S)
        lags.append((time.perf_counter() - asked - PERIOD_S) * 1000.0)
    return lags


def describe(lags: list[float]) -> str:
    ordered = sorted(lags)
    return (f"{statistics.median(ordered):.2f} / {ordered[int(0.99 * (len(ordered) - 1))]:.2f} / "
            f"{ordered[-1]:.2f} ms")


async def main_async(scenario_name: str, runs: int, world: World) -> None:
    true = load(scenario_name)
    prior = rotated_rates(true)
    estimator = FlightEstimator(prior, world=world)
    records = ModelFlight(true, 0).fly_cycle(solve_optimum(prior, PAPER)).records
    estimator.observe_all([r for r in records if r["kind"] in ("route", "packets")])
    snapshot = estimator.snapshot()
    replan(prior, snapshot, world=world)  # warm the imports and caches
    cpu, wall = [], []
    for _ in range(runs):
        plan = replan(prior, snapshot, world=world)
        cpu.append(plan.cpu_s)
        wall.append(plan.wall_s)
    from policies.exact.evaluation import model_of

    print(f"scenario {true.name}, {world} world: {model_of(prior, world).n_states} states")
    print(f"re-plan CPU: median {statistics.median(cpu):.3f} s, max {max(cpu):.3f} s; "
          f"wall: median {statistics.median(wall):.3f} s, max {max(wall):.3f} s ({runs} runs)")
    idle = await timer_lags(3.0)
    print(f"timer lag, no re-plan:           median / p99 / max {describe(idle)}")
    for kind in ("process", "thread"):
        worker = ReplanWorker(kind)  # type: ignore[arg-type]
        worker.start()
        stop = asyncio.Event()

        async def replanning(w: ReplanWorker = worker, stop: asyncio.Event = stop) -> int:
            n = 0
            while not stop.is_set():
                await w.replan(prior, snapshot, "certainty", n, False, world)
                n += 1
            return n

        task = asyncio.create_task(replanning())
        busy = await timer_lags(max(5.0, 5 * statistics.median(wall)))
        stop.set()
        done = await task
        worker.close()
        print(f"timer lag, re-plans back to back in a {kind}: median / p99 / max {describe(busy)} "
              f"({done} re-plans)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--world", choices=WORLDS, default="flight",
                        help="the world re-planned in (default flight, as the companion flies)")
    args = parser.parse_args()
    asyncio.run(main_async(args.scenario, args.runs, args.world))


if __name__ == "__main__":
    main()
