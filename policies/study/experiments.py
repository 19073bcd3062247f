"""The paper's experiments (section VI), reproduced against the exact optimum, in one call.

`run(out_dir, ...)` trains D3QL (the paper's γ and the average-reward mode) and tabular
Q-learning over several seeds and writes into `out_dir`:

- `fig2_learning_curves.png`: exact gain of the greedy policy against training steps at z = 10,
  median over seeds with the range between the lowest and highest seed as a band;
- `fig3_battery_flight.png`: one battery's flight under the learned average-mode policy: energy
  against slot, the speed level of each slot, the cells shaded;
- `fig4a_gain.png`, `fig4b_throughput.png`, `fig4c_energy.png`: the exact figures against the
  mean charging time z for the learners (IQM over seeds), the fixed speeds and the exact optima;
- `report.md`: the figures, their numbers, and the paper's claims marked holds / does not hold;
- `results.json`: every number the report is made of.

Every figure of a learned policy is its exact long-run figure (`policies.exact.evaluation`), not a
noisy running average of rewards, so the curves show what each policy is worth.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import Figures, exact_figures
from policies.exact.solver import solve_average, solve_discounted
from policies.io.finite_json import dumps_finite
from policies.learn import d3ql, qlearning
from policies.study.claims import claims, gain_at
from policies.study.compare import AVERAGE_GAMMA
from policies.study.seed_statistics import iqm
from policies.world.model import PAPER, IntArray, Model
from policies.world.scenario import Scenario, resolve

Z_VALUES = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
CURVE_Z = 10.0
"""Fig. 2 and Fig. 3 are made at the z measured closest to this (the paper's)."""
LEARNERS = ("d3ql", "d3ql-average", "qlearning")
LABELS = {
    "d3ql": "D3QL (scenario's γ, paper)",
    "d3ql-average": "D3QL, average-reward mode",
    "qlearning": "Q-learning (scenario's γ, paper)",
    "qlearning-average": "Q-learning, average mode (γ = 0.99)",
}


@dataclass(frozen=True)
class Run:
    """One learner's run: its final greedy policy and its learning curve (steps, exact gain)."""

    actions: IntArray
    curve: list[tuple[int, float]]


def train_learner(name: str, scenario: Scenario, steps: int, seed: int, every: int) -> Run:
    if name.startswith("d3ql"):
        objective: d3ql.Objective = "average" if name.endswith("average") else "discounted"
        curve: list[tuple[int, float]] = []

        def record(progress: d3ql.Progress) -> None:
            curve.append((progress.steps, exact_figures(scenario, progress.actions, PAPER).gain))

        config = d3ql.D3QLConfig(objective=objective)
        result = d3ql.train(scenario, steps, seed, config, report_every=every, on_progress=record,
                            world=PAPER)
        return Run(result.actions, curve)
    gamma = AVERAGE_GAMMA if name.endswith("average") else None
    q_config = qlearning.QLearningConfig(gamma=gamma, eval_every=every)
    q = qlearning.train(scenario, steps, seed, q_config, progress=False, world=PAPER)
    return Run(q.policy, [(p.steps, p.figures.gain) for p in q.curve])


def battery_flight(scenario: Scenario, actions: IntArray) -> list[dict[str, int]]:
    """The slots of the first battery from (0, E) under `actions`, until the energy runs out."""
    model = Model(scenario, PAPER)
    g, e = 0, scenario.E
    slots: list[dict[str, int]] = []
    while e > 0:
        a = int(actions[g, e])
        slots.append({"slot": len(slots), "g": g, "cell": g // scenario.L, "energy": e, "level": a})
        g, e = (g + int(model.advance[a])) % scenario.G, max(e - int(model.energy_cost[a]), 0)
    slots.append({"slot": len(slots), "g": g, "cell": g // scenario.L, "energy": 0, "level": -1})
    return slots


def run(out_dir: Path, scenario: Scenario, *, seeds: Sequence[int] = (0, 1, 2), steps: int = 50_000,
        z_values: Sequence[float] = Z_VALUES, curve_every: int = 1_000,
        log: Callable[[str], None] = print) -> dict[str, Any]:
    out_dir.mkdir(parents=True, exist_ok=True)
    curve_z = min(z_values, key=lambda z: abs(z - CURVE_Z))
    results: dict[str, Any] = {"scenario": scenario.name, "steps": steps, "seeds": list(seeds), "by_z": {},
                               "curve_z": f"{curve_z:g}", "curve_every": curve_every}
    curves: dict[str, list[list[tuple[int, float]]]] = {name: [] for name in LEARNERS}
    flight_policy: IntArray | None = None
    for z in z_values:
        world = scenario.with_charging_time(z)
        model = Model(world, PAPER)
        row: dict[str, Any] = {
            "optimum_average": exact_figures(world, solve_average(model).policy, PAPER).to_dict(),
            "optimum_discounted": exact_figures(world, solve_discounted(model).policy, PAPER).to_dict(),
        }
        for level in range(world.A):
            row[f"fixed{level}"] = exact_figures(world, fixed_speed(world, level), PAPER).to_dict()
        for name in LEARNERS:
            figures: list[Figures] = []
            for seed in seeds:
                r = train_learner(name, world, steps, seed, curve_every)
                figures.append(exact_figures(world, r.actions, PAPER))
                if z == curve_z:
                    curves[name].append(r.curve)
                    if name == "d3ql-average" and flight_policy is None:
                        flight_policy = r.actions
                log(f"z={z:g} {name} seed {seed}: gain {figures[-1].gain:.4f}")
            row[name] = {key: iqm([getattr(f, key) for f in figures]) for key in Figures.__dataclass_fields__}
            row[name]["runs"] = [f.to_dict() for f in figures]
        results["by_z"][f"{z:g}"] = row
    results["curves"] = {name: c for name, c in curves.items() if c}
    if flight_policy is not None:
        results["flight"] = battery_flight(scenario.with_charging_time(curve_z), flight_policy)
    results["claims"] = claims(results, scenario)
    plot_all(out_dir, results, scenario)
    (out_dir / "results.json").write_text(dumps_finite(results, indent=1) + "\n")
    (out_dir / "report.md").write_text(report(results, scenario))
    return results


def rejudge(out_dir: Path, scenario: Scenario) -> dict[str, Any]:
    """Judge the claims of an earlier run again from its `results.json` (no training) and rewrite
    `report.md`; a run made before `curve_z` and `curve_every` were recorded gets run()'s defaults."""
    path = out_dir / "results.json"
    results: dict[str, Any] = json.loads(path.read_text())
    results.setdefault("curve_z", f"{CURVE_Z:g}")
    results.setdefault("curve_every", 1_000)  # run()'s default
    results["claims"] = claims(results, scenario)
    path.write_text(dumps_finite(results, indent=1) + "\n")
    (out_dir / "report.md").write_text(report(results, scenario))
    return results


# --------------------------------------------------------------------------------------------
# Plots and the report


def plot_all(out_dir: Path, results: dict[str, Any], scenario: Scenario) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _plot_learning_curves(plt, out_dir, results, scenario)
    _plot_battery_flight(plt, out_dir, results, scenario)
    _plot_against_z(plt, out_dir, results, scenario)


COLORS = {"d3ql": "tab:blue", "d3ql-average": "tab:green", "qlearning": "tab:orange"}


def _plot_learning_curves(plt: Any, out_dir: Path, results: dict[str, Any], scenario: Scenario) -> None:
    """Fig. 2: gain against training steps, median and range over seeds."""
    curves = results.get("curves", {})
    if curves:
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for name, runs in curves.items():
            length = min(len(c) for c in runs)
            steps = np.array([s for s, _ in runs[0][:length]])
            gains = np.array([[g for _, g in c[:length]] for c in runs])
            ax.plot(steps, np.median(gains, axis=0), color=COLORS[name], label=LABELS[name])
            ax.fill_between(steps, gains.min(axis=0), gains.max(axis=0), color=COLORS[name], alpha=0.2)
        opt = results["by_z"].get(results["curve_z"])
        if opt:
            ax.axhline(opt["optimum_average"]["gain"], color="k", ls="--", lw=1, label="optimal gain (exact)")
            ax.axhline(opt["fixed0"]["gain"], color="grey", ls=":", lw=1, label="always slowest")
        ax.set_xlabel("training steps (environment slots)")
        ax.set_ylabel("average reward per slot (exact gain)")
        seeds = len(next(iter(curves.values())))
        ax.set_title(f"Fig. 2: learning on '{scenario.name}', z = {results['curve_z']} ({seeds} seeds)")
        ax.legend(fontsize=8, loc="lower right")
        fig.tight_layout()
        fig.savefig(out_dir / "fig2_learning_curves.png", dpi=120)
        plt.close(fig)


def _plot_battery_flight(plt: Any, out_dir: Path, results: dict[str, Any], scenario: Scenario) -> None:
    """Fig. 3: one battery under the learned policy, energy and speed level by slot."""
    import matplotlib.patches

    flight = results.get("flight")
    if flight:
        fig, ax = plt.subplots(figsize=(8, 4.2))
        slots = [s["slot"] for s in flight]
        ax.plot(slots, [s["energy"] for s in flight], color="k", lw=1.5, label="energy")
        cell_colors = plt.get_cmap("Pastel1")
        for s in flight[:-1]:
            ax.axvspan(s["slot"], s["slot"] + 1, color=cell_colors(s["cell"]), alpha=0.6, lw=0)
        ax2 = ax.twinx()
        levels = [s["level"] for s in flight[:-1]]
        ax2.step(slots[:-1], levels, where="post", color="tab:red", label="speed level")
        ax2.set_ylim(-0.5, scenario.A - 0.5)
        ax2.set_yticks(range(scenario.A))
        ax2.set_ylabel("speed level (red)")
        ax.set_xlabel("slot")
        ax.set_ylabel("energy units (black)")
        handles = [matplotlib.patches.Patch(color=cell_colors(c), label=f"cell {c} (p = {p:g})")
                   for c, p in enumerate(scenario.iot.p)]
        ax.legend(handles=handles, fontsize=8, loc="upper right")
        ax.set_title("Fig. 3: one battery under the learned policy "
                     f"(D3QL average mode, z = {results['curve_z']})")
        fig.tight_layout()
        fig.savefig(out_dir / "fig3_battery_flight.png", dpi=120)
        plt.close(fig)


def _plot_against_z(plt: Any, out_dir: Path, results: dict[str, Any], scenario: Scenario) -> None:
    """Fig. 4a-c: gain, throughput and energy per slot against the mean charging time z."""
    by_z = results["by_z"]
    zs = sorted(by_z, key=float)
    x = [float(z) for z in zs]
    panels = (("a", "gain", "average reward per slot (gain)"), ("b", "throughput", "packets per slot"),
              ("c", "energy_per_slot", "energy units per slot"))
    for letter, key, label in panels:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        ax.plot(x, [by_z[z]["optimum_average"][key] for z in zs], "k-", lw=2, label="exact optimum (average)")
        ax.plot(x, [by_z[z]["optimum_discounted"][key] for z in zs], "k--", lw=1,
                label=f"exact optimum (γ = {scenario.gamma:g})")
        for name in LEARNERS:
            ax.plot(x, [by_z[z][name][key] for z in zs], "o-", color=COLORS[name],
                    label=LABELS[name] + " (IQM)")
        for level in range(scenario.A):
            ax.plot(x, [by_z[z][f"fixed{level}"][key] for z in zs], "s:", ms=4, color=f"C{5 + level}",
                    label=f"fixed speed {level} ({scenario.uav.speeds_mps[level]:g} m/s)")
        ax.set_xlabel("mean charging time z (slots)")
        ax.set_ylabel(label)
        ax.set_title(f"Fig. 4{letter}: {label} against z")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out_dir / f"fig4{letter}_{key.split('_')[0]}.png", dpi=120)
        plt.close(fig)


def command(results: dict[str, Any], scenario: Scenario) -> str:
    """The command line that reproduces this run."""
    zs = " ".join(sorted(results["by_z"], key=float))
    seeds = results["seeds"]
    shipped = resolve(scenario.name)
    where = scenario.name if shipped.exists() and shipped == Path(scenario.source) else scenario.source
    line = (f"policies experiments --out DIR --scenario {where} --seeds {len(seeds)} "
            f"--steps {results['steps']} --z {zs} --curve-every {results['curve_every']}")
    # The command line runs seeds 0..K-1; other seeds come only from a Python call of `run`.
    return line if seeds == list(range(len(seeds))) else f"{line} (seeds {seeds}, from run())"


def report(results: dict[str, Any], scenario: Scenario) -> str:
    by_z = results["by_z"]
    zs = sorted(by_z, key=float)
    lines = [
        f"# The paper's experiments on '{scenario.name}'",
        "",
        f"Learners trained for {results['steps']:,} environment steps from seeds {results['seeds']}; every "
        "figure of a learned policy is the exact long-run figure of its greedy policy (IQM over seeds).",
        f"γ = {scenario.gamma:g} (the scenario's); the average mode trains with γ = {AVERAGE_GAMMA:g}. "
        f"Made by `{command(results, scenario)}`.",
        "",
        "## The paper's claims",
        "",
        "Each verdict follows from the threshold beside it; every number is this run's "
        "(`policies.study.claims`).",
        "",
        "| claim | measured | threshold | verdict | reason |",
        "| --- | --- | --- | --- | --- |",
    ]
    for c in results["claims"]:
        columns = [c["claim"], c["measured"], c["threshold"], f"**{c['verdict']}**", c["reason"]]
        lines.append("| " + " | ".join(columns) + " |")
    lines += ["", f"## Fig. 2: learning curves (z = {results['curve_z']})", "",
              "![Fig. 2](fig2_learning_curves.png)", ""]
    curves = results.get("curves", {})
    if curves:
        lines += ["| steps | " + " | ".join(LABELS[n] for n in curves) + " |",
                  "| --- |" + " --- |" * len(curves)]
        for s in (5_000, 10_000, 20_000, 30_000, 50_000):
            if s <= results["steps"]:
                cells = " | ".join(f"{gain_at(c, s):.3f}" for c in curves.values())
                lines.append(f"| {s:,} | {cells} |")
    lines += ["", f"## Fig. 3: one battery's flight (z = {results['curve_z']})", "",
              "![Fig. 3](fig3_battery_flight.png)", ""]
    lines += ["## Fig. 4: against the mean charging time", "",
              "![Fig. 4a](fig4a_gain.png) ![Fig. 4b](fig4b_throughput.png) ![Fig. 4c](fig4c_energy.png)", ""]
    names = ["optimum_average", "optimum_discounted", *LEARNERS] + [f"fixed{k}" for k in range(scenario.A)]
    for key in ("gain", "throughput", "energy_per_slot"):
        lines += [f"### {key}", "", "| policy | " + " | ".join(f"z = {z}" for z in zs) + " |",
                  "| --- |" + " --- |" * len(zs)]
        for n in names:
            lines.append(f"| {LABELS.get(n, n)} | " + " | ".join(f"{by_z[z][n][key]:.3f}" for z in zs) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"
