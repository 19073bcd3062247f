"""IQM and its bootstrap interval on hand-made numbers; `policies compare` on tiny."""

from __future__ import annotations

import json

import pytest

from policies.cli import main
from policies.study.seed_statistics import bootstrap_iqm, iqm


def test_iqm_drops_the_outer_quarters():
    assert iqm([100.0, 1.0, 2.0, 3.0, -50.0]) == pytest.approx(2.0)  # 5 runs: one dropped each side
    assert iqm([1.0, 2.0, 3.0, 4.0]) == pytest.approx(2.5)  # 4 runs: the middle two
    assert iqm([7.0]) == 7.0


def test_bootstrap_interval_brackets_the_iqm_and_is_reproducible():
    values = [0.90, 0.95, 0.97, 0.98, 0.99, 1.0]
    a = bootstrap_iqm(values, seed=1)
    assert a.ci_low <= a.iqm <= a.ci_high
    assert min(values) <= a.ci_low and a.ci_high <= max(values)
    assert a == bootstrap_iqm(values, seed=1)
    same = bootstrap_iqm([0.5] * 5)
    assert (same.iqm, same.ci_low, same.ci_high) == (0.5, 0.5, 0.5)


def test_compare_command_reports_every_agent(capsys):
    code = main(["compare", "--scenario", "tiny", "--agents", "d3ql", "qlearning", "--seeds", "2",
                 "--steps", "1000", "--world", "paper", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert [a["agent"] for a in out["agents"]] == ["d3ql", "qlearning"]
    for agent in out["agents"]:
        assert len(agent["runs"]) == 2
        fraction = agent["fraction_of_optimal_gain"]
        assert 0 < fraction["ci_low"] <= fraction["iqm"] <= fraction["ci_high"] <= 1 + 1e-12
        gains = sorted(run["gain"] for run in agent["runs"])
        assert agent["gain"]["iqm"] == pytest.approx(sum(gains) / 2)  # two runs: IQM is their mean


def test_compare_refuses_an_unknown_agent(capsys):
    assert main(["compare", "--scenario", "tiny", "--agents", "sarsa"]) == 2
