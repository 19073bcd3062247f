"""The claims logic of `policies experiments`, fed hand-made results: each verdict flips at its threshold,
and every reason speaks of the scenario and the figures it was given."""

from __future__ import annotations

import copy
import dataclasses

import pytest

from policies.study import claims
from policies.world.scenario import IoT, Learning


def figures(gain, throughput=3.0, energy=2.0):
    return {"gain": gain, "throughput": throughput, "energy_per_slot": energy, "value_start": 10 * gain}


def hand_made(z_gains):
    """Results with, per z, the gains of the optima, two fixed speeds and the learners."""
    by_z = {}
    for z, g in z_gains.items():
        by_z[z] = {
            "optimum_average": figures(g["optimum"]),
            "optimum_discounted": figures(g["optimum"] * 0.97),
            "fixed0": figures(g["fixed0"], throughput=4.0, energy=1.5),
            "fixed1": figures(g["fixed1"], throughput=3.0, energy=3.0),
            "d3ql": figures(g["d3ql"]),
            "d3ql-average": figures(g["d3ql-average"]),
            "qlearning": figures(g["qlearning"]),
        }
    return {"by_z": by_z, "curve_z": next(iter(z_gains)), "steps": 50_000, "seeds": [0, 1, 2]}


@pytest.fixture
def world(tiny):
    # Not paper: γ = 0.8, K = 7 nodes in each of the two cells, the second cell the sparse one.
    return dataclasses.replace(tiny, iot=IoT(p=(0.6, 0.05), nodes_per_cell=(7, 7)), learning=Learning(0.8))


BASE = {
    "3": {"optimum": 12.0, "fixed0": 11.0, "fixed1": 10.0, "d3ql": 11.5, "d3ql-average": 11.8,
          "qlearning": 11.0},
    "20": {"optimum": 9.0, "fixed0": 8.6, "fixed1": 6.5, "d3ql": 8.0, "d3ql-average": 8.7,
           "qlearning": 7.5},
}


def with_gain(results, z, name, gain):
    out = copy.deepcopy(results)
    out["by_z"][z][name]["gain"] = gain
    return out


def test_ahead_of_qlearning_flips_at_ten_percent(world):
    results = hand_made(BASE)
    results["curves"] = {"d3ql": [[(5_000, 10.8), (10_000, 11.0)]],
                         "qlearning": [[(0, 11.0), (10_000, 10.0)]]}
    holds = claims.ahead_of_qlearning(results, world)
    assert holds is not None
    assert holds["verdict"] == "holds" and "+10.0%" in holds["measured"]
    assert "+10%" in holds["threshold"]
    results["curves"]["d3ql"] = [[(10_000, 10.9)]]
    fails = claims.ahead_of_qlearning(results, world)
    assert fails is not None and fails["verdict"] == "does not hold"
    # The reason's figures are this run's: always-slowest 11/12, Q-learning from 11/12 down to 10/12,
    # the γ = 0.8 optimum's cap 0.97, all at z = 3.
    reason = fails["reason"]
    assert "91.7% of the optimal gain" in reason and "falls to 83.3%" in reason
    assert "γ = 0.8" in reason and "97.0%" in reason and "0.9" not in reason.replace("0.97", "")
    assert "z = 3" in fails["claim"]


def test_ahead_of_fixed_speeds_flips_at_thirty_percent(world):
    # Largest margin: the average mode's 8.7 against fixed1's 6.5 at z = 20, +33.8%.
    results = hand_made(BASE)
    verdict = claims.ahead_of_fixed_speeds(results, world)
    assert verdict["verdict"] == "holds"
    assert "+33.8%" in verdict["measured"] and "z = 20" in verdict["measured"]
    assert "level 1 (10 m/s)" in verdict["measured"] and "+30%" in verdict["threshold"]
    lower = with_gain(with_gain(results, "20", "d3ql-average", 8.4), "20", "d3ql", 8.0)  # +29.2%
    assert claims.ahead_of_fixed_speeds(lower, world)["verdict"] == "does not hold"
    # A margin above the paper's 40% still supports "up to 40%": no upper bound.
    higher = with_gain(results, "20", "fixed1", 5.0)
    assert claims.ahead_of_fixed_speeds(higher, world)["verdict"] == "holds"


def test_the_claims_table_shows_where_a_learner_is_below_a_fixed_speed(world):
    results = hand_made(BASE)
    rows = {r["claim"]: r for r in claims.against_best_fixed_speed(results, world)}
    average = rows["D3QL average mode at least as good as every fixed speed, at every z"]
    assert average["verdict"] == "holds"
    assert "+1.16%" in average["measured"]  # 8.7 / 8.6 − 1 at z = 20, the smaller margin
    discounted = rows["D3QL (discounted) at least as good as every fixed speed, at every z"]
    # 8.0 against always-slowest's 8.6 at z = 20: −6.98%; 11.5 against 11.0 at z = 3 is ahead.
    assert discounted["verdict"] == "does not hold"
    assert "z = 20 (level 0 (5 m/s): -6.98%)" in discounted["measured"]
    assert "z = 3" not in discounted["measured"]
    below = with_gain(results, "20", "d3ql-average", 8.55)
    row = claims.against_best_fixed_speed(below, world)[1]
    assert row["verdict"] == "does not hold" and "-0.58%" in row["measured"]


def flight(levels_by_cell):
    slots = [{"slot": i, "g": 0, "cell": c, "energy": 10 - i, "level": lv}
             for i, (c, lv) in enumerate(levels_by_cell)]
    return [*slots, {"slot": len(slots), "g": 0, "cell": 0, "energy": 0, "level": -1}]


def test_slow_where_dense_flips_with_the_levels_flown(world):
    # Cell 0 is the dense one here (K·p = 4.2), cell 1 the sparse one (0.35): judged by K·p, not by index.
    results = hand_made(BASE)
    results["flight"] = flight([(0, 0), (0, 0), (1, 1), (1, 1)])
    holds = claims.slow_where_dense(results, world)
    assert holds is not None and holds["verdict"] == "holds"
    assert "cell 0 (K·p = 4.2): 0.00" in holds["measured"]
    assert "cell 1 (K·p = 0.35): 1.00" in holds["measured"]
    results["flight"] = flight([(0, 1), (0, 1), (1, 0), (1, 1)])
    fails = claims.slow_where_dense(results, world)
    assert fails is not None and fails["verdict"] == "does not hold"
    assert "densest cell 0 (K·p = 4.2) flown at 1.00" in fails["reason"]


def test_fastest_when_charging_is_short_flips_with_the_gains(world):
    results = hand_made(BASE)
    fails = claims.fastest_when_charging_is_short(results, world)
    assert fails["verdict"] == "does not hold" and "z = 3" in fails["measured"]
    # The reason carries this run's throughputs and this scenario's K.
    assert "K = 7 nodes per cell" in fails["reason"] and "3.00 packets per slot" in fails["reason"]
    assert "4.00" in fails["reason"] and "16" not in fails["reason"]
    flipped = with_gain(results, "3", "fixed1", 11.2)
    assert claims.fastest_when_charging_is_short(flipped, world)["verdict"] == "holds"


def test_every_claim_states_its_threshold(world):
    results = hand_made(BASE)
    results["curves"] = {"d3ql": [[(10_000, 11.0)]], "qlearning": [[(10_000, 10.0)]]}
    results["flight"] = flight([(0, 0), (1, 1)])
    rows = claims.claims(results, world)
    assert len(rows) == 6
    for row in rows:
        assert row["threshold"].startswith("holds if")
        assert row["verdict"] in ("holds", "does not hold")
        assert row["reason"]
