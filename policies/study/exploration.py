"""Which exploration rule learns fastest: certainty equivalence, optimism, posterior sampling.

Each rule flies `cycles` battery cycles of the true world (`policies.adapt.ModelFlight`) from a
wrong prior, re-planning exactly at each charge; what it is judged by is the exact gain, in the
true world, of the table flown in each cycle, as a fraction of the true optimum. `cycles_to_1pct`
is the first cycle from which every later table is within 1% of the optimum (None: not within
`cycles`). `ModelFlight` flies the paper's world, so the study solves and judges in it (`PAPER`).
"""

from __future__ import annotations

import random
import statistics
from dataclasses import dataclass
from typing import Any

from policies.adapt import Rule, exact_gain, replan, solve_optimum
from policies.adapt.model_flight import ModelFlight
from policies.estimate import FlightEstimator, Prior
from policies.world.model import PAPER, IntArray
from policies.world.scenario import Scenario


@dataclass(frozen=True)
class RuleRun:
    rule: Rule
    seed: int
    ratio_per_cycle: tuple[float, ...]
    """Exact true gain / true optimum of the table flown in each cycle (cycle 0: the prior's table)."""
    final_ratio: float
    """The same for the table planned after the last cycle (what the flight would fly next)."""
    realized_per_slot: float
    cycles_to_1pct: int | None
    max_p_error: float


def cycles_to_within(ratios: tuple[float, ...], tolerance: float = 0.01) -> int | None:
    for start in range(len(ratios)):
        if all(r >= 1.0 - tolerance for r in ratios[start:]):
            return start
    return None


def run_rule(true: Scenario, prior: Scenario, rule: Rule, seed: int, cycles: int,
             prior_weight: float | None = None, replan_every: int | None = None) -> RuleRun:
    """`replan_every`: also re-plan every this many route slots within a cycle (None: at charges only)."""
    optimum = exact_gain(true, solve_optimum(true, PAPER), PAPER)
    estimator = FlightEstimator(prior, Prior.from_scenario(prior, prior_weight), world=PAPER)
    rng = random.Random(10_000 + seed)
    flight = ModelFlight(true, seed)
    plan = replan(prior, estimator, rule, rng=rng, world=PAPER)
    ratios, reward, slots = [], 0.0, 0

    def retable(records: list[dict[str, Any]]) -> IntArray | None:
        flown = sum(r["kind"] == "route" for r in records)
        if replan_every is None or flown % replan_every:
            return None
        partial = estimator.snapshot()
        partial.observe_all(records)
        return replan(prior, partial, rule, rng=rng, world=PAPER).actions

    for _ in range(cycles):
        ratios.append(exact_gain(true, plan.actions, PAPER) / optimum)
        cycle = flight.fly_cycle(plan.actions, retable if replan_every else None)
        estimator.observe_all(cycle.records)
        reward += cycle.reward
        slots += cycle.slots
        plan = replan(prior, estimator, rule, rng=rng, world=PAPER)
    error = max(abs(a - b) for a, b in zip(estimator.estimates().p, true.iot.p, strict=True))
    ratio_tuple = tuple(ratios)
    final = exact_gain(true, plan.actions, PAPER) / optimum
    return RuleRun(rule, seed, ratio_tuple, final, reward / slots, cycles_to_within(ratio_tuple), error)


def median_cycles(runs: list[RuleRun]) -> float | None:
    """Median cycles to within 1%, a run that never got there counting as beyond every other."""
    values = [r.cycles_to_1pct if r.cycles_to_1pct is not None else 10**9 for r in runs]
    m = statistics.median(values)
    return None if m >= 10**9 else m
