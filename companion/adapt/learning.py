"""Learning while flying: the estimator fed from the slot log, exact re-plans in a worker thread.

The mission hands every slot-log line it writes to `observe` and asks `at_slot(k)` at each slot
boundary which table to fly (`companion.flight.mission.Replanning`). Around that:

- **packets**: a route slot's packet count is known only once its packets have reached the store, so
  `at_slot` writes a `packets` line for each route slot whose settling time (`settle_wall_s`) has
  passed: d from the cell the companion read, the count from other cells, and whether the IoT
  collector was subscribed throughout without a reconnection (else `complete: false`, and the
  estimator leaves the slot out: a broker outage must not read as zero packets);
- **re-planning**: when a charge begins, once the last route slots have settled, and (with
  `replan_every_slots`) every that many route slots, a snapshot of the estimator goes to a worker
  process (`companion.adapt.worker`: a thread would hold the GIL against the setpoint stream) that
  solves the believed scenario exactly in the world the companion flies (`policies.adapt.replan`,
  `AdaptConfig.world`: the flight world); the
  slot loop and the setpoint stream never wait for it. The new table takes over at the first slot
  boundary after it is ready, with a `policy_update` event (QoS 1) carrying the estimates, their
  intervals and the predicted gain;
- **persistence**: the statistics are saved in the companion's store after each re-plan and at the
  end (`EstimateStore`), and `restore()` goes on from them when the next flight starts.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from companion.adapt.estimate_store import EstimateStore
from companion.adapt.worker import ReplanWorker, WorkerKind
from companion.flight.record import Reporting
from companion.flight.speed_policy import FLOWN_WORLD, SpeedPolicy
from policies.adapt import DEFAULT_RULE, Plan, Rule, replan
from policies.estimate import PACKETS_KIND, EstimateError, FlightEstimator, Prior
from policies.world.model import World
from policies.world.scenario import Scenario

log = logging.getLogger(__name__)

SETTLE_WALL_S = 0.5
"""Wall seconds after a route slot's record before its packet count is taken as final."""


class PacketSource(Protocol):
    """What the learner reads off the IoT collector (`companion.iot.collector.IotCollector`)."""

    def packets_in_slot_cell(self, slot: int, cell: int) -> int: ...

    def packets_in_slot(self, slot: int) -> int: ...

    @property
    def connections(self) -> int: ...

    @property
    def subscribed(self) -> bool: ...


@dataclass(frozen=True)
class AdaptConfig:
    rule: Rule = DEFAULT_RULE
    uniform_prior: bool = False
    """Beta(1, 1) for every cell instead of the scenario's p."""
    prior_weight: float | None = None
    """Node-slots the scenario's p is worth per cell (None: K_c, one slot)."""
    learn_energy: bool = False
    """Re-plan with the measured energy per level (`policies.estimate.calibrated` says why not by default)."""
    replan_every_slots: int | None = None
    """Also re-plan every this many route slots (None: at each charge only)."""
    seed: int = 0
    """Seed of posterior sampling (re-plan n draws with seed + n)."""
    worker: WorkerKind = "process"
    world: World = FLOWN_WORLD
    """The world the tables are solved and judged in, and the estimator reads the time away in: the
    one the companion flies (docs/flight-world.md), so that a re-plan optimizes what is flown."""
    settle_wall_s: float = SETTLE_WALL_S


@dataclass
class _Pending:
    slot: int
    cell: int
    due_wall_s: float
    connections: int
    subscribed: bool


class Learning:
    """Owns the estimator and the table flown; the mission asks it at each slot boundary."""

    def __init__(self, scenario: Scenario, config: AdaptConfig, policy: SpeedPolicy, reporting: Reporting,
                 packets: PacketSource | None, store: EstimateStore | None = None) -> None:
        self.scenario = scenario
        self.config = config
        prior = (Prior.uniform(scenario) if config.uniform_prior
                 else Prior.from_scenario(scenario, config.prior_weight))
        self.estimator = FlightEstimator(scenario, prior, world=config.world)
        self.policy = policy
        self.reporting = reporting
        self.packets = packets
        self.store = store
        self.rng = random.Random(config.seed)
        self.updates: list[dict[str, Any]] = []
        self.plans: list[Plan] = []
        self.restored = False
        self._pending: list[_Pending] = []
        self._write: Callable[[dict[str, Any]], None] = lambda _line: None
        self._ready: tuple[Plan, str] | None = None
        self._task: asyncio.Task[None] | None = None
        self._route_slots = 0
        self.unreadable = 0
        self.worker = ReplanWorker(config.worker)
        self._replans = 0
        self.replan_windows: list[tuple[float, float]] = []
        """`time.monotonic()` when each re-plan in the worker was asked for and when it came back
        (to tell the setpoint stream's gaps during a re-plan from the others)."""
        self.final_plan: Plan | None = None
        """The last plan made, adopted or not (one made at the last charge is never flown here)."""

    # -- before and after the flight --------------------------------------------------------------------
    def restore(self) -> None:
        """Go on from the statistics a previous flight saved in the store (if they fit this scenario)."""
        if self.store is None:
            return
        state = self.store.load(self.scenario.name)
        if state is None:
            return
        try:
            self.estimator.restore(state)
        except EstimateError as exc:
            log.warning("saved estimates not used: %s", exc)
            return
        self.restored = True
        self.reporting.event("estimates_restored", {"records": self.estimator.records,
                                                    "p_estimate": list(self.estimator.estimates().p)})

    def initial_plan(self) -> Plan:
        """The believed world's optimum before flying (synchronous: call it before the flight)."""
        plan = replan(self.scenario, self.estimator, self.config.rule, rng=self.rng,
                      learn_energy=self.config.learn_energy, world=self.config.world)
        self._adopt(plan, None, "start")
        return plan

    def attach(self, write: Callable[[dict[str, Any]], None]) -> None:
        """The mission's slot-log writer; the packets lines go through it (and come back to `observe`).
        Starts the re-plan worker: before the flight, not during it."""
        self.estimator.new_flight()
        self._write = write
        self.worker.start()

    async def finish(self, wall_s_per_slot: float) -> None:
        """The flight is over: let the last slots settle, log their packets, save the statistics."""
        if self._task is not None:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task
        if self._pending:
            await asyncio.sleep(max(self.config.settle_wall_s, wall_s_per_slot))
            self._emit(float("inf"))
        if self.store is not None:
            await asyncio.to_thread(self.store.save, self.scenario.name, self.estimator.state())
        await asyncio.to_thread(self.worker.close)

    # -- during the flight ---------------------------------------------------------------------------
    def observe(self, line: dict[str, Any]) -> None:
        """Every line the mission writes to its slot log, in order. Never raises into the flight: a
        line the estimator cannot read is logged and left out (the flight goes on with its table)."""
        try:
            self._observe(line)
        except Exception:
            self.unreadable += 1
            log.exception("adaptive learner: slot-log line not learned from: %s", line)

    def _observe(self, line: dict[str, Any]) -> None:
        self.estimator.observe(line)
        if line.get("kind") == "route" and line.get("speed_level") is not None:
            source = self.packets
            self._pending.append(_Pending(int(line["slot"]), int(line["cell"]),
                                          time.monotonic() + self.config.settle_wall_s,
                                          source.connections if source else -1,
                                          bool(source and source.subscribed)))
            self._route_slots += 1
            every = self.config.replan_every_slots
            if every and self._route_slots % every == 0 and (self._task is None or self._task.done()):
                self._task = asyncio.get_running_loop().create_task(
                    self._replan(int(line["slot"]), "slots", None, settle=False), name="replan")

    def at_slot(self, slot: int) -> SpeedPolicy:
        """Slot `slot` starts: log the settled packet counts, adopt a finished plan; the table to fly.
        Whatever goes wrong here, the current table flies on."""
        try:
            self._emit(time.monotonic())
            if self._ready is not None:
                (plan, reason), self._ready = self._ready, None
                self._adopt(plan, slot, reason)
        except Exception:
            log.exception("adaptive learner: at slot %d; the current table flies on", slot)
        return self.policy

    def charge_began(self, slot: int) -> None:
        """The UAV leaves the route to charge: re-plan once the cycle's last route slots have settled."""
        running = self._task if self._task is not None and not self._task.done() else None
        replanning = self._replan(slot, "charge", running, settle=True)
        self._task = asyncio.get_running_loop().create_task(replanning, name="replan")

    async def _replan(self, slot: int, reason: str, after: asyncio.Task[None] | None, *,
                      settle: bool) -> None:
        if after is not None:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await after
        if settle:
            await asyncio.sleep(self.config.settle_wall_s)
            self._emit(time.monotonic())
        snapshot = self.estimator.snapshot()
        try:
            self._replans += 1
            asked = time.monotonic()
            plan = await self.worker.replan(self.scenario, snapshot, self.config.rule,
                                            self.config.seed + self._replans, self.config.learn_energy,
                                            self.config.world)
            self.replan_windows.append((asked, time.monotonic()))
            if self.store is not None:
                await asyncio.to_thread(self.store.save, self.scenario.name, snapshot.state())
        except Exception:  # a failed re-plan leaves the current table flying
            log.exception("re-plan at slot %d failed; the current table flies on", slot)
            return
        self._ready = (plan, reason)
        self.final_plan = plan

    # -- helpers ---------------------------------------------------------------------------------------
    def _emit(self, now: float) -> None:
        source = self.packets
        while self._pending and self._pending[0].due_wall_s <= now:
            p = self._pending.pop(0)
            if source is None:
                d, other, complete = 0, 0, False
            else:
                d = source.packets_in_slot_cell(p.slot, p.cell)
                other = source.packets_in_slot(p.slot) - d
                complete = p.subscribed and source.subscribed and source.connections == p.connections
            self._write({"kind": PACKETS_KIND, "slot": p.slot, "cell": p.cell, "packets": d,
                         "other_cells": other, "complete": complete})

    def _adopt(self, plan: Plan, slot: int | None, reason: str) -> None:
        self.plans.append(plan)
        self.final_plan = plan if self.final_plan is None else self.final_plan
        self.policy = SpeedPolicy(plan.actions, self.scenario, source=f"adaptive:{len(self.plans)}")
        event = {"update": len(self.plans), "slot": slot, "reason": reason, **plan.event()}
        self.updates.append(event)
        self.reporting.event("policy_update", event)
