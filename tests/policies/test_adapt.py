"""Re-planning from estimates, the model-world flight that writes slot logs, the exploration study."""

from __future__ import annotations

import random

import pytest

from policies.adapt import ModelFlight, believed_world, exact_gain, replan, rotated_rates, solve_optimum
from policies.estimate import FlightEstimator
from policies.study.exploration import cycles_to_within, run_rule
from policies.world.scenario import load


def test_model_flight_records_give_back_the_world() -> None:
    paper = load("paper")
    flight = ModelFlight(paper, seed=4)
    estimator = FlightEstimator(paper, world="paper")  # the model flight flies the paper's world
    actions = solve_optimum(paper, "paper")
    cycles = [flight.fly_cycle(actions) for _ in range(40)]
    for cycle in cycles:
        estimator.observe_all(cycle.records)
    e = estimator.estimates()
    assert all(lo <= p <= hi for p, (lo, hi) in zip(paper.iot.p, e.p_interval, strict=True))
    for level, cost in enumerate(paper.uav.energy_cost):
        if e.energy[level].samples:
            assert e.energy[level].mean == cost  # the model's e − m_a, exactly
    away = e.away_slots
    assert away.samples == 39 and away.low is not None and away.high is not None
    assert away.low <= 1 + paper.z <= away.high
    assert sum(c.packets for c in cycles) == sum(c.packets for c in e.cells)


def test_common_random_numbers_across_policies() -> None:
    paper = load("paper")
    slow = ModelFlight(paper, seed=1).fly_cycle(solve_optimum(paper, "paper") * 0)
    again = ModelFlight(paper, seed=1).fly_cycle(solve_optimum(paper, "paper") * 0)
    assert slow.records == again.records
    fast = ModelFlight(paper, seed=1).fly_cycle(solve_optimum(paper, "paper") * 0 + 2)
    # Same battery cycle, same slot on it: the same draws (here the first slot's, in cell 0 both times).
    assert slow.records[1] == fast.records[1]


def test_each_rule_believes_its_own_p() -> None:
    tiny = load("tiny")
    estimator = FlightEstimator(tiny, world="paper")
    flight = ModelFlight(tiny, seed=0)
    estimator.observe_all(flight.fly_cycle(solve_optimum(tiny, "paper")).records)
    e = estimator.estimates()
    assert believed_world(tiny, estimator, "certainty", random.Random(0)).iot.p == e.p
    optimistic = believed_world(tiny, estimator, "optimism", random.Random(0)).iot.p
    assert optimistic == tuple(c.high for c in e.cells)
    a = believed_world(tiny, estimator, "sampling", random.Random(5)).iot.p
    assert a == believed_world(tiny, estimator, "sampling", random.Random(5)).iot.p != e.p
    with pytest.raises(ValueError, match="unknown exploration rule"):
        believed_world(tiny, estimator, "greedy", random.Random(0))  # type: ignore[arg-type]


def test_replan_from_a_wrong_prior_reaches_the_optimum() -> None:
    paper = load("paper")
    prior = rotated_rates(paper)
    run = run_rule(paper, prior, "certainty", seed=0, cycles=6)
    assert run.ratio_per_cycle[0] < 0.9  # the prior's table
    assert run.final_ratio >= 0.99 and run.cycles_to_1pct is not None and run.cycles_to_1pct <= 3
    plan = replan(prior, FlightEstimator(prior, world="paper"), world="paper")
    assert plan.predicted_gain == pytest.approx(exact_gain(prior, plan.actions, "paper"))
    assert plan.cpu_s < 1.0
    assert set(plan.event()) >= {"predicted_gain", "p_estimate", "p_interval", "away_slots", "rule", "world"}


def test_replan_solves_and_predicts_in_the_flight_world_by_default() -> None:
    paper = load("paper")
    prior = rotated_rates(paper)
    plan = replan(prior, FlightEstimator(prior))
    assert plan.flown_in == "flight" and plan.event()["world"] == "flight"
    assert (plan.actions == solve_optimum(prior, "flight")).all()
    assert plan.predicted_gain == exact_gain(prior, plan.actions, "flight")
    paper_world = exact_gain(prior, solve_optimum(prior, "paper"), "paper")
    assert plan.predicted_gain < 0.6 * paper_world  # not the paper's figure
    with pytest.raises(ValueError, match="time away in the paper world"):
        replan(prior, FlightEstimator(prior, world="paper"))  # its swap time is another world's z


def test_cycles_to_within() -> None:
    assert cycles_to_within((0.8, 0.995, 0.98, 0.999, 1.0)) == 3
    assert cycles_to_within((0.995, 1.0)) == 0
    assert cycles_to_within((0.9, 0.95)) is None
