"""A mock that flies one world while the companion believes another (`companion demo --world`).

The two must share everything the companion maps telemetry and rewards with (route, geometry,
speeds, battery, reward, nodes per cell); they may differ in what the companion is meant to learn:
the rates p, the charging time and the energy per level (and their names and learning settings).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from policies.io.finite_json import dumps_finite
from policies.world.model import FLIGHT, World
from policies.world.scenario import Scenario, ScenarioError

MAY_DIFFER = {("iot", "p"), ("charging", "mean_slots"), ("uav", "energy_cost"), ("learning", "gamma")}


def check_same_route(true: Scenario, believed: Scenario) -> None:
    """Raise `ScenarioError` naming every key that differs and must not."""
    a, b = true.to_dict(), believed.to_dict()
    differ = []
    for table in sorted(set(a) | set(b)):
        if table == "name":
            continue
        ta, tb = a.get(table), b.get(table)
        if not isinstance(ta, dict) or not isinstance(tb, dict):
            if ta != tb:
                differ.append(table)
            continue
        for key in sorted(set(ta) | set(tb)):
            if (table, key) not in MAY_DIFFER and ta.get(key) != tb.get(key):
                differ.append(f"{table}.{key}: world {_short(ta.get(key))}, scenario {_short(tb.get(key))}")
    if differ:
        raise ScenarioError(f"--world {true.source} and --scenario {believed.source} must fly the same route "
                            f"(only p, charging and energy per level may differ): " + "; ".join(differ))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def true_world_as_flown(true: Scenario, away_slots: list[int], world: World) -> Scenario:
    """The world the mock flew, as the tables are judged in it. In the flight world that is TRUE
    itself: its out and back legs are the model's, its swap the mock's (mean z). The paper's world has
    no transit: its z then stands for the whole time away this flight measured, as in
    `companion.report.summary`."""
    if world == FLIGHT or not away_slots:
        return true
    return true.with_charging_time(max(sum(away_slots) / len(away_slots) - 1.0, 1.0))


def write_updates(learning: Any, out: Path) -> Path:
    """Each policy change (the `policy_update` events, one JSON line each) and its table (`tables.npz`,
    key `update_N`), for benches that judge every table flown."""
    path = out / "policy_updates.jsonl"
    path.write_text("".join(dumps_finite(u) + "\n" for u in learning.updates), encoding="utf-8")
    tables = {f"update_{i + 1}": plan.actions for i, plan in enumerate(learning.plans)}
    np.savez_compressed(out / "tables.npz", **tables)
    return path


def setpoint_gaps(stream: Any, learning: Any | None) -> dict[str, Any]:
    """The setpoint stream's gaps past `LONG_GAP_S`, each placed in autopilot time and marked when a
    re-plan was running in the worker then (the gap overlaps the re-plan's wall window)."""
    if stream is None:
        return {}
    windows = learning.replan_windows if learning is not None else []
    gaps = []
    for gap in stream.long_gaps:
        began = gap.ended_wall_s - gap.gap_ms / 1000.0
        during = any(began < end and gap.ended_wall_s > start for start, end in windows)
        gaps.append({"autopilot_s": round(gap.ended_autopilot_s, 3), "gap_ms": round(gap.gap_ms, 1),
                     "during_replan": during})
    return {"setpoint_gaps_over_100ms": stream.gaps_over_100ms, "setpoint_long_gaps": gaps,
            "replans_timed": len(windows)}


def adaptive_figures(true: Scenario, away_slots: list[int], learning: Any) -> dict[str, Any]:
    """What `--adapt` adds to the demo's summary: the final estimates and how the tables do in truth.

    `adapted_gain_true`: the table flown at the end; `final_plan_gain_true`: the plan made from every
    cycle, at the last charge (the flight ended before it could take over; the next flight's first
    table is solved from the same estimates)."""
    from policies.adapt import exact_gain as gain_in
    from policies.adapt import solve_optimum

    flown_in: World = learning.config.world
    world = true_world_as_flown(true, away_slots, flown_in)

    def exact_gain(scenario: Scenario, actions: Any) -> float:
        return gain_in(scenario, actions, flown_in)

    estimates = learning.estimator.estimates()
    plans = learning.plans
    optimum = exact_gain(world, solve_optimum(world, flown_in))
    adapted = exact_gain(world, learning.policy.actions)
    final = learning.final_plan
    return {
        "p_estimate": list(estimates.p),  # unrounded: `policies calibrate` on the slot log gives these
        "p_interval": [list(i) for i in estimates.p_interval],
        "p_true": list(true.iot.p),
        "swap_slots_estimate": round(estimates.swap_slots.mean, 4),
        "policy_updates": len(learning.updates),
        "replan_cpu_s_max": round(max((p.cpu_s for p in plans), default=0.0), 4),
        "adapted_gain_true": adapted,
        "final_plan_gain_true": exact_gain(world, final.actions) if final is not None else adapted,
        "prior_gain_true": exact_gain(world, plans[0].actions) if plans else None,
        "optimal_gain_true": optimum,
        "adapted_fraction_of_optimum": adapted / optimum if optimum else None,
        "true_world": (f"{true.source} in the flight world (z = {world.z:.3f})" if flown_in == FLIGHT else
                       f"{true.source} in the paper's world with the measured time away (z = {world.z:.3f})"),
        "replan_world": flown_in,
    }
