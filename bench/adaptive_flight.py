"""Adaptive flight against the mock: from a wrong prior (rates rotated), three flights of the same
seed (common random numbers in the mock), `companion demo` at speedup 10:

(a) `prior-optimum`: the prior's exact average-reward optimum;
(b) `d3ql-prior`: D3QL (average mode, 5·10⁴ steps, seed 0) trained offline on the prior;
(c) `adaptive`: `--adapt` (certainty equivalence, re-planned at each charge).

    python bench/adaptive_flight.py --scenario bench/scenarios/rect5.toml --charges 12

Printed per flight: realized gain with its 95% interval from battery cycles (renewal-reward), the
realized gain of each battery cycle, the exact gain in the true flight world (the world the
companion flies and re-plans in) of each table flown ÷ that world's optimum, the cycles flown
before the table is within 1% of it, packets stored vs published, the setpoint stream's longest gap and the
re-plans' CPU; for (c) also the final estimates against the truth and `policies calibrate` on the
flight's slot log against the online estimates.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sqlite3
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from policies.adapt import exact_gain, rotated_rates, solve_optimum
from policies.artifacts.artifact import write_artifact
from policies.estimate import to_toml
from policies.study.exploration import cycles_to_within
from policies.study.renewal_reward import BatteryCycle, renewal_reward_gain
from policies.world.model import FLIGHT
from policies.world.scenario import Scenario, load

sys.path.insert(0, str(Path(__file__).resolve().parent))
from adaptive_vs_d3ql import d3ql_table

ATTEMPTS = 3


def demo(
    true: Scenario, prior_path: Path, out: Path, charges: int, speedup: float, seed: int, extra: list[str]
) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    command = [
        sys.executable,
        "-m",
        "companion",
        "demo",
        "--scenario",
        str(prior_path),
        "--world",
        true.source,
        "--charges",
        str(charges),
        "--speedup",
        str(speedup),
        "--seed",
        str(seed),
        "--out",
        str(out),
        "--json",
        *extra,
    ]
    for attempt in range(1, ATTEMPTS + 1):
        done = subprocess.run(command, capture_output=True, text=True, timeout=3600)
        if done.returncode == 0:
            summary: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
            summary["attempt"] = attempt
            return summary
        # A loaded machine can stall the setpoint stream past PX4's offboard-loss timeout (1 s of the
        # autopilot's time: 100 ms of wall time at speedup 10): the mock's failsafe takes the vehicle.
        last = [line for line in done.stderr.splitlines() if line.strip()][-1:]
        kept = out.with_name(f"{out.name}-failed-{attempt}")
        shutil.rmtree(kept, ignore_errors=True)
        out.rename(kept)  # kept for a look (the mock's truth log says when its failsafe took over)
        out.mkdir()
        print(json.dumps({"flight_failed": str(kept), "attempt": attempt, "returncode": done.returncode,
                          "why": last}), flush=True)
    raise SystemExit(f"{out}: {ATTEMPTS} attempts failed")


def battery_cycles(scenario: Scenario, out: Path) -> list[tuple[int, BatteryCycle]]:
    """(first slot, cycle) of each complete battery cycle, from the slot log and the packet store."""
    with sqlite3.connect(out / "packets.sqlite") as db:
        per_slot = Counter(dict(db.execute("SELECT slot, COUNT(*) FROM packet GROUP BY slot").fetchall()))
    records = [json.loads(line) for line in (out / "slots.jsonl").read_text().splitlines() if line.strip()]
    records = [r for r in records if r.get("kind") != "packets"]
    r = scenario.reward
    cycles: list[tuple[int, BatteryCycle]] = []
    start, route, away, reward, packets = None, 0, 0, 0.0, 0
    for rec in records:
        if rec["kind"] == "route":
            if away and start is not None:  # back on the route: the cycle ends
                cycles.append((start, BatteryCycle(route, away, reward, packets)))
                start, route, away, reward, packets = None, 0, 0, 0.0, 0
            if start is None:
                start = rec["slot"]
            d = per_slot[rec["slot"]]
            route += 1
            packets += d
            reward += r.omega + r.w1 * d - r.w2 * scenario.uav.energy_cost[rec["speed_level"]]
        elif rec["kind"] in ("depleted", "away"):
            away += 1
    if start is not None and away:  # the flight ended back on the route after its last charge
        cycles.append((start, BatteryCycle(route, away, reward, packets)))
    return cycles


def gaps_by_cause(scenario: Scenario, summary: dict[str, Any], out: Path) -> dict[str, Any]:
    """The setpoint stream's gaps past 50 ms: where each fell (the slot-log kind of its slot: on the
    route, the depleted slot that starts the charge loop, away) and whether a re-plan was running."""
    kinds = {}
    for line in (out / "slots.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if rec.get("kind") != "packets":
            kinds[rec["slot"]] = rec["kind"]
    rows = []
    for gap in summary.get("setpoint_long_gaps", []):
        known = isinstance(gap["autopilot_s"], float | int) and math.isfinite(gap["autopilot_s"])
        slot = int(gap["autopilot_s"] // scenario.uav.slot_s) if known else None
        rows.append({**gap, "slot": slot, "kind": kinds.get(slot, "before/after the slots")})
    over = [r for r in rows if r["gap_ms"] > 100.0]
    return {
        "gaps_over_50ms": len(rows),
        "gaps_over_100ms": len(over),
        "gaps_over_100ms_during_replan": sum(r["during_replan"] for r in over),
        "gaps_over_100ms_by_kind": dict(Counter(r["kind"] for r in over)),
        "gaps_over_50ms_during_replan": sum(r["during_replan"] for r in rows),
        "replans_timed": summary.get("replans_timed", 0),
        "longest": sorted(rows, key=lambda r: -r["gap_ms"])[:5],
    }


def judge(
    name: str, true: Scenario, summary: dict[str, Any], out: Path, tables: list[tuple[int | None, Any]]
) -> dict[str, Any]:
    cycles = battery_cycles(true, out)
    optimum = exact_gain(true, solve_optimum(true, FLIGHT), FLIGHT)
    ratios = []
    for start, _ in cycles:
        flown = [t for slot, t in tables if slot is None or slot <= start][-1]
        ratios.append(exact_gain(true, flown, FLIGHT) / optimum)
    estimate = renewal_reward_gain([c for _, c in cycles])
    row = {
        "policy": name,
        "realized": estimate.gain,
        "ci95": estimate.ci95,
        "cycles": len(cycles),
        "per_cycle": [round(c.reward / c.slots, 3) for _, c in cycles],
        "ratios": [round(x, 4) for x in ratios],
        "to_1pct": cycles_to_within(tuple(ratios)),
        "optimum_true": optimum,
        "stored": summary["packets_stored"],
        "published": summary["packets_published"],
        "max_gap_ms": summary["setpoint_max_gap_ms"],
        "away_slots": [c.away_slots for _, c in cycles],
        "gaps": gaps_by_cause(true, summary, out),
        "attempt": summary["attempt"],
    }
    print(json.dumps(row), flush=True)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", default="bench/scenarios/rect5.toml", help="the true world")
    parser.add_argument("--charges", type=int, default=12)
    parser.add_argument("--speedup", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/bench-adaptive-flight"))
    parser.add_argument("--only", choices=("prior-optimum", "d3ql-prior", "adaptive"), action="append")
    args = parser.parse_args()
    true = load(args.scenario)
    prior = rotated_rates(true)
    base = args.out / true.name
    base.mkdir(parents=True, exist_ok=True)
    prior_path = base / "prior.toml"
    prior_path.write_text(to_toml(prior, "the true world with its cells' rates rotated by one"))
    prior = load(prior_path)
    flights = args.only or ["prior-optimum", "d3ql-prior", "adaptive"]
    for name in flights:
        out = base / name
        if name == "adaptive":
            summary = demo(true, prior_path, out, args.charges, args.speedup, args.seed, ["--adapt"])
            updates = [json.loads(x) for x in (out / "policy_updates.jsonl").read_text().splitlines()]
            npz = np.load(out / "tables.npz")
            tables = [(u["slot"], npz[f"update_{u['update']}"]) for u in updates]
        else:
            actions = (
                solve_optimum(prior, FLIGHT)
                if name == "prior-optimum"
                else d3ql_table(prior, Path("out/bench-adaptive"), FLIGHT)
            )
            artifact = write_artifact(
                base / f"{name}-artifact",
                prior,
                actions,
                algorithm=name,
                objective="average",
                hyperparameters={},
                steps=None,
                seed=None,
            )
            summary = demo(
                true, prior_path, out, args.charges, args.speedup, args.seed, ["--policy", str(artifact)]
            )
            tables = [(None, actions)]
        row = judge(name, true, summary, out, tables)
        if name == "adaptive":
            calibrate = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "policies",
                    "calibrate",
                    str(out / "slots.jsonl"),
                    "--scenario",
                    str(prior_path),
                    "--json",
                ],
                capture_output=True,
                text=True,
                timeout=600,
            )
            offline = json.loads(calibrate.stdout.strip().splitlines()[-1])
            error = max(abs(a - b) for a, b in zip(summary["p_estimate"], true.iot.p, strict=True))
            print(
                json.dumps(
                    {
                        "p_true": list(true.iot.p),
                        "p_estimate": summary["p_estimate"],
                        "p_interval": summary["p_interval"],
                        "max_p_error": error,
                        "calibrate_equals_online": offline["p_estimate"] == summary["p_estimate"]
                        and offline["p_interval"] == summary["p_interval"],
                        "final_plan_fraction": summary["final_plan_gain_true"] / summary["optimal_gain_true"],
                        "replan_cpu_s_max": summary["replan_cpu_s_max"],
                        "policy_updates": summary["policy_updates"],
                        "realized": row["realized"],
                    }
                ),
                flush=True,
            )


if __name__ == "__main__":
    main()
