"""Where re-plans run: a process of their own, so that the event loop never waits for them.

A re-plan is numpy work interleaved with Python; in a thread of the companion's process it holds
the GIL for up to the interpreter's switch interval at a time, again and again, and the event loop
that streams the setpoints waits each time (bench/replan_cost.py measured the timer lag). A worker
process has its own interpreter. It is started (`spawn`: the companion's process has MAVSDK's native
threads, which a fork would copy in an unknown state) and warmed up before the flight, and kept for
the whole flight; `thread` remains for tests and for platforms without processes.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import multiprocessing
import random
from typing import Literal

from policies.adapt import Plan, Rule, replan
from policies.estimate import FlightEstimator
from policies.world.model import World
from policies.world.scenario import Scenario

WorkerKind = Literal["process", "thread"]


def _warm() -> bool:
    import policies.exact.solver  # noqa: F401  (the imports are most of a first call's cost)

    return True


def _replan(scenario: Scenario, estimator: FlightEstimator, rule: Rule, seed: int, learn_energy: bool,
            world: World) -> Plan:
    return replan(scenario, estimator, rule, rng=random.Random(seed), learn_energy=learn_energy, world=world)


class ReplanWorker:
    def __init__(self, kind: WorkerKind = "process") -> None:
        self.kind = kind
        self._pool: concurrent.futures.Executor | None = None

    def start(self) -> None:
        """Start the worker and load its imports (before the flight: a spawn takes a second or two)."""
        if self._pool is not None:
            return
        if self.kind == "process":
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=1, mp_context=multiprocessing.get_context("spawn"))
        else:
            self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="replan")
        self._pool.submit(_warm).result()

    async def replan(self, scenario: Scenario, estimator: FlightEstimator, rule: Rule, seed: int,
                     learn_energy: bool, world: World) -> Plan:
        if self._pool is None:
            self.start()
        assert self._pool is not None
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._pool, _replan, scenario, estimator, rule, seed, learn_energy,
                                          world)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
