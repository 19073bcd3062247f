"""The companion's learner: packet records from the collector's counts, re-plans, persistence."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from builders import adaptive_tiny

from companion.adapt import AdaptConfig, EstimateStore, Learning
from companion.adapt.worker import WorkerKind
from companion.flight.speed_policy import SpeedPolicy
from policies.adapt import exact_gain, rotated_rates, solve_optimum
from policies.cli import main as policies_main
from policies.estimate import FlightEstimator
from policies.exact.evaluation import model_of
from policies.world.scenario import load

TRUTH = adaptive_tiny()
FLOWN = model_of(TRUTH, "flight")
SWAP_SLOTS = 3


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
            "cell": g // 4, "location": g % 4, "energy": energy, "speed_level": level,
            "along_m": TRUTH.route.location_step_m * (g + 0.5),
            "cross_m": 0.1, "faults": []}


def make(tmp_path: Path, packets: Packets, events: Events, worker: WorkerKind = "thread"
         ) -> tuple[Learning, list[dict[str, Any]]]:
    prior = rotated_rates(TRUTH)  # believes p = (0.9, 0.02): wrong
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
                    rng: np.random.Generator, full: bool = False) -> int:
    """One battery cycle of `adaptive_tiny`'s flight world at level 0 everywhere: slots of 1 unit
    from the energy on resuming (full at the start) while the next slot affords the reserve, then
    the flight out, the swap and the flight back."""
    k = start
    for e in range(TRUTH.E if full else int(FLOWN.return_energy[0]), int(FLOWN.reserve[0]), -1):
        learning.at_slot(k)
        g = (k - start) % 8
        packets.counts[k, g // 4] = int(rng.binomial(8, truth[g // 4]))
        write(route(k, g, e, 0))
        k += 1
    learning.at_slot(k)
    write({"slot": k, "kind": "depleted", "global_location": 0, "energy": int(FLOWN.reserve[0])})
    learning.charge_began(k)
    assert learning._task is not None
    await learning._task
    away = int(FLOWN.out_slots[0]) + SWAP_SLOTS + int(FLOWN.back_slots[0])
    for slot in range(k + 1, k + away):
        write({"slot": slot, "kind": "away"})
    return k + away


async def test_learns_replans_and_adopts_at_a_slot_boundary(tmp_path: Path) -> None:
    packets, events = Packets(), Events()
    learning, log = make(tmp_path, packets, events)
    prior_plan = learning.initial_plan()
    truth = TRUTH
    k = 0
    rng = np.random.default_rng(1)
    for cycle in range(10):
        k = await fly_cycle(learning, packets, learning._write, k, truth.iot.p, rng, full=cycle == 0)
        before = learning.policy
        assert learning.at_slot(k) is not before  # the finished plan takes over at this boundary
    updates = [d for kind, d in events.events if kind == "policy_update"]
    assert len(updates) == 11 and updates[0]["slot"] is None and updates[-1]["slot"] == k
    last = updates[-1]
    assert abs(last["p_estimate"][0] - 0.02) < 0.05 and abs(last["p_estimate"][1] - 0.9) < 0.1
    assert all(lo <= p <= hi for p, (lo, hi) in zip(last["p_estimate"], last["p_interval"], strict=True))
    # Planned during the 10th charge: its length is known only when the route resumes. The swap
    # time is the time away less the flight world's flight out and back (6 + 6 slots on tiny).
    assert last["world"] == "flight"
    out_back = int(FLOWN.out_slots[0] + FLOWN.back_slots[0])
    assert out_back == 12
    assert last["away_slots"]["samples"] == 9 and last["away_slots"]["mean"] == out_back + SWAP_SLOTS
    assert last["swap_slots"]["mean"] == SWAP_SLOTS == last["charging_mean_slots"]
    # Judged exactly in the flight world the tables are flown in.
    optimum = exact_gain(truth, solve_optimum(truth, "flight"), "flight")
    final = exact_gain(truth, learning.policy.actions, "flight")
    assert last["predicted_gain"] == round(exact_gain(learning.plans[-1].world, learning.policy.actions,
                                                      "flight"), 6)
    assert final >= 0.99 * optimum and exact_gain(truth, prior_plan.actions, "flight") < 0.6 * optimum
    # Every route slot got its packets record, complete.
    counted = [r for r in log if r["kind"] == "packets"]
    # 24 − 5 on the first battery, then return_energy 18 − reserve 5 on each of the 9 others.
    assert len(counted) == 19 + 9 * 13 and all(r["complete"] for r in counted)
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
    k = await fly_cycle(learning, packets, write, 0, TRUTH.iot.p, rng, full=True)
    await fly_cycle(learning, packets, write, k, TRUTH.iot.p, rng)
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

    prior.write_text(to_toml(rotated_rates(TRUTH)))
    assert policies_main(["calibrate", str(path), "--scenario", str(prior), "--out", str(out)]) == 0
    assert load(out).iot.p == online.p
    assert load(out).charging.mean_slots == online.swap_slots.mean == SWAP_SLOTS  # the flight world's z
    offline = FlightEstimator(rotated_rates(TRUTH))
    offline.observe_all(log)
    assert offline.estimates() == online
    # Read in the paper's world, the same log gives the time away less one slot as z: not the online figure.
    assert policies_main(["calibrate", str(path), "--scenario", str(prior), "--world", "paper",
                          "--out", str(out)]) == 0
    assert load(out).charging.mean_slots == online.away_slots.mean - 1 != online.swap_slots.mean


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
