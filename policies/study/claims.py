"""The paper's claims held against one run of `policies experiments`, on the scenario it ran.

Each claim is judged by a threshold stated beside its verdict (`THRESHOLDS`), and every number in
its measurement and its reason is computed from the run's own figures (`results`, as
`policies.study.experiments.run` makes it) and the scenario's own parameters: nothing here is a
figure of `paper` written down in advance.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from policies.study.seed_statistics import iqm
from policies.world.scenario import Scenario

AHEAD_OF_QLEARNING = 0.10
"""D3QL's gain at least 10% above Q-learning's after 10^4 steps: the paper's 15%, less a third."""
AHEAD_OF_FIXED = 0.30
"""The largest margin over a fixed speed at least +30%: the paper's 40%, less a quarter."""
EARLY_STEPS = 10_000
"""Where the paper compares D3QL with Q-learning (Fig. 2)."""
LEARNED = ("d3ql", "d3ql-average")
NAMES = {"d3ql": "D3QL (discounted)", "d3ql-average": "D3QL average mode"}

HOLDS, FAILS = "holds", "does not hold"


def gain_at(curves: Sequence[Sequence[Sequence[float]]], steps: int) -> float:
    """IQM over seeds of the exact gain at the last checkpoint at or before `steps`."""
    picks = []
    for curve in curves:
        before = [g for s, g in curve if s <= steps]
        picks.append(before[-1] if before else curve[0][1])
    return iqm(picks)


def _verdict(ok: bool) -> str:
    return HOLDS if ok else FAILS


def _fixed_levels(row: dict[str, Any]) -> list[int]:
    return sorted(int(k[len("fixed"):]) for k in row if k.startswith("fixed"))


def _speed(scenario: Scenario, level: int) -> str:
    return f"level {level} ({scenario.uav.speeds_mps[level]:g} m/s)"


def _nodes(scenario: Scenario) -> str:
    k = scenario.iot.nodes_per_cell
    counts = str(k[0]) if len(set(k)) == 1 else ", ".join(map(str, k))
    return f"K = {counts} nodes per cell"


def ahead_of_qlearning(results: dict[str, Any], scenario: Scenario) -> dict[str, str] | None:
    curves = results.get("curves", {})
    if "d3ql" not in curves or "qlearning" not in curves:
        return None
    z = results["curve_z"]
    row = results["by_z"][z]
    best = row["optimum_average"]["gain"]
    d, q = gain_at(curves["d3ql"], EARLY_STEPS), gain_at(curves["qlearning"], EARLY_STEPS)
    q_start = gain_at(curves["qlearning"], 0)
    ahead = d / q - 1
    ok = ahead >= AHEAD_OF_QLEARNING
    slowest = row["fixed0"]["gain"] / best
    cap = row["optimum_discounted"]["gain"] / best
    trend = "falls" if q < q_start else "rises"
    reason = (
        f"D3QL is {'ahead' if ahead >= 0 else 'behind'} by {ahead:+.1%}. An untrained Q-table's greedy "
        f"policy flies {_speed(scenario, 0)} everywhere (untried entries tie and break to level 0), "
        f"{slowest:.1%} of the optimal gain here; Q-learning's first checkpoint is at "
        f"{q_start / best:.1%} and it {trend} to {q / best:.1%} by {EARLY_STEPS:,} steps, while any "
        f"γ = {scenario.gamma:g} policy is capped at the γ = {scenario.gamma:g} optimum's {cap:.1%}"
    )
    return {
        "claim": f"D3QL about 15% ahead of Q-learning after {EARLY_STEPS:,} steps (z = {z})",
        "measured": f"D3QL gain {d:.3f}, Q-learning {q:.3f}: D3QL {ahead:+.1%}",
        "threshold": f"holds if D3QL ≥ {AHEAD_OF_QLEARNING:+.0%} ahead",
        "verdict": _verdict(ok),
        "reason": reason,
    }


def ahead_of_fixed_speeds(results: dict[str, Any], scenario: Scenario) -> dict[str, str]:
    """The paper's 'up to 40%': the largest margin of the better learner over the worst fixed speed."""
    by_z = results["by_z"]
    best_margin, at, worst_level, learner = -np.inf, "", 0, ""
    for z, row in by_z.items():
        levels = _fixed_levels(row)
        worst = min(levels, key=lambda k: row[f"fixed{k}"]["gain"])
        for name in LEARNED:
            margin = row[name]["gain"] / row[f"fixed{worst}"]["gain"] - 1
            if margin > best_margin:
                best_margin, at, worst_level, learner = margin, z, worst, name
    ok = best_margin >= AHEAD_OF_FIXED
    return {
        "claim": "D3QL up to 40% ahead of fixed-speed policies",
        "measured": f"largest margin {best_margin:+.1%}: {NAMES[learner]} against "
                    f"{_speed(scenario, worst_level)} at z = {at}",
        "threshold": f"holds if the largest margin ≥ {AHEAD_OF_FIXED:+.0%}",
        "verdict": _verdict(ok),
        "reason": (f"the worst fixed speed here is {_speed(scenario, worst_level)} at z = {at}; the "
                   "margin over the best fixed speed is the next row"),
    }


def against_best_fixed_speed(results: dict[str, Any], scenario: Scenario) -> list[dict[str, str]]:
    """For each learner: where it is below the best fixed speed, and by how much (one row each)."""
    out = []
    by_z = results["by_z"]
    for name in LEARNED:
        margins = []
        for z, row in by_z.items():
            levels = _fixed_levels(row)
            best = max(levels, key=lambda k: row[f"fixed{k}"]["gain"])
            margins.append((z, best, row[name]["gain"] / row[f"fixed{best}"]["gain"] - 1))
        below = [(z, k, m) for z, k, m in margins if m < 0]
        low = min(margins, key=lambda t: t[2])
        high = max(margins, key=lambda t: t[2])
        if below:
            measured = "below the best fixed speed at " + ", ".join(
                f"z = {z} ({_speed(scenario, k)}: {m:+.2%})" for z, k, m in below)
        else:
            measured = f"ahead of the best fixed speed at every z, by {low[2]:+.2%} (z = {low[0]}) to " \
                       f"{high[2]:+.2%} (z = {high[0]})"
        out.append({
            "claim": f"{NAMES[name]} at least as good as every fixed speed, at every z",
            "measured": measured,
            "threshold": "holds if its gain ≥ the best fixed speed's at every z measured",
            "verdict": _verdict(not below),
            "reason": (f"largest margin {high[2]:+.2%} at z = {high[0]}, smallest {low[2]:+.2%} at "
                       f"z = {low[0]} (best fixed speed there: {_speed(scenario, low[1])})"),
        })
    return out


def slow_where_dense(results: dict[str, Any], scenario: Scenario) -> dict[str, str] | None:
    flight = results.get("flight")
    if not flight:
        return None
    per_cell: dict[int, list[int]] = {}
    for s in flight[:-1]:
        per_cell.setdefault(s["cell"], []).append(s["level"])
    mean_level = {c: float(np.mean(v)) for c, v in sorted(per_cell.items())}
    expected = [k * p for k, p in zip(scenario.iot.nodes_per_cell, scenario.iot.p, strict=True)]
    flown = list(mean_level)
    dense = max(flown, key=lambda c: expected[c])
    sparse = min(flown, key=lambda c: expected[c])
    ok = dense != sparse and mean_level[dense] < mean_level[sparse]
    return {
        "claim": "fast through sparse cells, slow through the dense one (Fig. 3)",
        "measured": "mean speed level per cell over one battery: " + ", ".join(
            f"cell {c} (K·p = {expected[c]:.2g}): {m:.2f}" for c, m in mean_level.items()),
        "threshold": "holds if the mean level in the densest cell flown < in the sparsest",
        "verdict": _verdict(ok),
        "reason": (f"densest cell {dense} (K·p = {expected[dense]:.2g}) flown at {mean_level[dense]:.2f}, "
                   f"sparsest cell {sparse} (K·p = {expected[sparse]:.2g}) at {mean_level[sparse]:.2f}"),
    }


def fastest_when_charging_is_short(results: dict[str, Any], scenario: Scenario) -> dict[str, str]:
    by_z = results["by_z"]
    z = min(by_z, key=float)
    row = by_z[z]
    top = max(_fixed_levels(row))
    fast, slow = row[f"fixed{top}"], row["fixed0"]
    ok = fast["gain"] > slow["gain"]
    lost = slow["throughput"] - fast["throughput"]
    reason = (
        f"with {_nodes(scenario)} and z = {z}, the fastest fixed speed collects {fast['throughput']:.2f} "
        f"packets per slot against the slowest's {slow['throughput']:.2f} ({lost:+.2f} for the slowest) and "
        f"spends {fast['energy_per_slot']:.2f} energy units per slot against {slow['energy_per_slot']:.2f}"
    )
    return {
        "claim": "the fastest fixed speed ahead of the slowest when charging is short",
        "measured": f"z = {z}: fastest gain {fast['gain']:.3f}, slowest {slow['gain']:.3f}",
        "threshold": f"holds if the fastest's gain > the slowest's at the shortest z measured ({z})",
        "verdict": _verdict(ok),
        "reason": reason,
    }


def claims(results: dict[str, Any], scenario: Scenario) -> list[dict[str, str]]:
    """Every claim this run can judge, each with its measurement, threshold, verdict and reason."""
    out: list[dict[str, str]] = []
    first = ahead_of_qlearning(results, scenario)
    if first is not None:
        out.append(first)
    out.append(ahead_of_fixed_speeds(results, scenario))
    out += against_best_fixed_speed(results, scenario)
    dense = slow_where_dense(results, scenario)
    if dense is not None:
        out.append(dense)
    out.append(fastest_when_charging_is_short(results, scenario))
    return out
