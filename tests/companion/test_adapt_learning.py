"""The companion's learner: packet records from the collector's counts, re-plans, persistence."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from companion.adapt import AdaptConfig, EstimateStore, Learning
from companion.adapt.worker import WorkerKind
from companion.flight.speed_policy import SpeedPolicy
from policies.adapt import exact_gain, rotated_rates, solve_optimum
from policies.cli import main as policies_main
from policies.estimate import FlightEstimator
from policies.world.scenario import load


class Packets:
    def __init__(self) -> None:
        self.counts: Counter[tuple[int, int]] = Counter()
        self.connections = 1
        self.subscribed = True

    def packets_in_slot_cell(self, slot: int, cell: int) -> int:
        return self.counts[slot, cell]

    def packets_in_slot(self, slot: int) -> int:
        return sum(n for (k, _), n in self.counts.items() if k == slot)


class Events:
    def __init__(self) -> None:
        self.events: list[tuple[str, dict[str, Any]]] = []

    def slot(self, report: dict[str, Any]) -> None:
        pass

    def event(self, kind: str, details: dict[str, Any]) -> None:
        self.events.append((kind, details))


def route(slot: int, g: int, energy: int, level: int) -> dict[str, Any]:
    return {"slot": slot, "autopilot_time_s": float(slot), "kind": "route", "global_location": g,
            "cell": g // 4, "location": g % 4, "energy": energy, "speed_level": level, "along_m": 0.0,
            "cross_m": 0.1, "faults": []}


def make(tmp_path: Path, packets: Packets, events: Events, worker: WorkerKind = "thread"
         ) -> tuple[Learning, list[dict[str, Any]]]:
    tiny = load("tiny")
    prior = rotated_rates(tiny)  # believes p = (0.6, 0.05): wrong
    learning = Learning(prior, AdaptConfig(settle_wall_s=0.0, worker=worker),
                        SpeedPolicy(np.zeros((prior.G, prior.E + 1), dtype=np.int64), prior), events, packets,
                        EstimateStore(tmp_path / "store.sqlite"))
    log: list[dict[str, Any]] = []

    def write(record: dict[str, Any]) -> None:
        log.append(json.loads(json.dumps(record)))
        learning.observe(record)

    learning.attach(write)
    return learning, log


async def fly_cycle(learning: Learning, packets: Packets, write: Any, start: int, truth: tuple[float, ...],
                    rng: np.random.Generator) -> int:
    """One cycle of the tiny world at level 0 everywhere: 12 slots of 1 unit, then a charge."""
    k = start
    for e in range(12, 0, -1):
        learning.at_slot(k)
        g = (k - start) % 8
        packets.counts[k, g // 4] = int(rng.binomial(8, truth[g // 4]))
        write(route(k, g, e, 0))
        k += 1
    learning.at_slot(k)
    write({"slot": k, "kind": "depleted", "global_location": 0, "energy": 0})
    learning.charge_began(k)
    assert learning._task is not None
    await learning._task
    for away in range(k + 1, k + 4):
        write({"slot": away, "kind": "away"})
    return k + 4


async def test_learns_replans_and_adopts_at_a_slot_boundary(tmp_path: Path) -> None:
    packets, events = Packets(), Events()
    learning, log = make(tmp_path, packets, events)
    prior_plan = learning.initial_plan()
    truth = load("tiny")
    k = 0
    rng = np.random.default_rng(1)
    for _ in range(10):
        k = await fly_cycle(learning, packets, learning._write, k, truth.iot.p, rng)
        before = learning.policy
        assert learning.at_slot(k) is not before  # the finished plan takes over at this boundary
    updates = [d for kind, d in events.events if kind == "policy_update"]
    assert len(updates) == 11 and updates[0]["slot"] is None and updates[-1]["slot"] == k
    last = updates[-1]
    assert abs(last["p_estimate"][0] - 0.05) < 0.1 and abs(last["p_estimate"][1] - 0.6) < 0.1
    assert all(lo <= p <= hi for p, (lo, hi) in zip(last["p_estimate"], last["p_interval"], strict=True))
    # Planned during the 10th charge: its length is known only when the route resumes.
    assert last["away_slots"]["samples"] == 9 and last["away_slots"]["mean"] == 4.0
    optimum = exact_gain(truth.with_charging_time(3.0), solve_optimum(truth.with_charging_time(3.0)))
    final = exact_gain(truth.with_charging_time(3.0), learning.policy.actions)
    assert final >= 0.99 * optimum > exact_gain(truth, prior_plan.actions)
    # Every route slot got its packets record, complete.
    counted = [r for r in log if r["kind"] == "packets"]
    assert len(counted) == 10 * 12 and all(r["complete"] for r in counted)
    learning.worker.close()


async def test_a_reconnection_marks_the_slots_in_between_incomplete(tmp_path: Path) -> None:
    packets, events = Packets(), Events()
    learning, log = make(tmp_path, packets, events)
    learning.observe(route(0, 0, 12, 0))
    packets.connections = 2  # the collector lost its broker and came back
    learning.observe(route(1, 1, 11, 0))
    packets.subscribed = False
    learning.observe(route(2, 2, 10, 0))
    packets.subscribed = True
    learning.observe(route(3, 3, 9, 0))
    learning.at_slot(4)
    assert [r["complete"] for r in log] == [False, True, False, True]
    assert learning.estimator.estimates().excluded["packets_incomplete"] == 2
    learning.worker.close()


async def test_a_restart_goes_on_learning_and_calibrate_reproduces_it(tmp_path: Path) -> None:
    packets, events = Packets(), Events()
    learning, log = make(tmp_path, packets, events, worker="process")  # as in flight
    write = learning._write
    rng = np.random.default_rng(2)
    k = await fly_cycle(learning, packets, write, 0, (0.05, 0.6), rng)
    await fly_cycle(learning, packets, write, k, (0.05, 0.6), rng)
    await learning.finish(0.0)
    online = learning.estimator.estimates()
    assert learning.updates and learning.final_plan is not None  # re-planned in the worker process
    again, _ = make(tmp_path, Packets(), Events())
    again.restore()
    assert again.restored and again.estimator.estimates() == online
    # The slot log alone gives the same estimates offline.
    path = tmp_path / "slots.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in log))
    out = tmp_path / "cal.toml"
    prior = tmp_path / "prior.toml"
    from policies.estimate import to_toml

    prior.write_text(to_toml(rotated_rates(load("tiny"))))
    assert policies_main(["calibrate", str(path), "--scenario", str(prior), "--out", str(out)]) == 0
    assert load(out).iot.p == online.p
    offline = FlightEstimator(rotated_rates(load("tiny")))
    offline.observe_all(log)
    assert offline.estimates() == online


async def test_a_line_it_cannot_read_never_reaches_the_flight(tmp_path: Path) -> None:
    packets, events = Packets(), Events()
    learning, _ = make(tmp_path, packets, events)
    learning.observe({"kind": "route", "slot": "not a number"})
    learning.observe({"kind": "bogus"})
    assert learning.unreadable == 2
    learning.observe(route(1, 0, 12, 0))
    assert learning.at_slot(2) is learning.policy
    assert learning.estimator.estimates().cells[0].slots == 1
    learning.worker.close()
