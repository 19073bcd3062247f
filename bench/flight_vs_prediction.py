"""Issue 9's check: does the flight realize what the flight world predicts, and does the optimum win?

    .venv/bin/python bench/flight_vs_prediction.py [--scenarios paper bench/scenarios/rect5.toml ...]
        [--charges 10] [--speedup 10] [--seed 0] [--out out/bench/flight_vs_prediction] [--json FILE]

Not under `nice`: the flights run against the wall clock (speedup 10), and a starved companion
loses OFFBOARD to PX4's failsafe.

For each scenario (by default `paper` and three held-out ones under bench/scenarios/: `rect5`, a
150 m × 50 m rectangle with the station outside it; `six6`, no `[flight]` table; `triangle`, corners
of 90° to 143° of turn, the station outside), the exact average-reward optimum of
the flight world is solved and flown with `companion demo` for `--charges` battery cycles, then each
fixed speed (`--policy fixed:LEVEL`) with the same seed: the mock's swap times and packets are
common random numbers, so the comparison is paired. Printed per flight: the prediction (exact gain
in the flight world), the realized gain, its 95 % interval from the battery cycles
(policies.study.renewal_reward), the half-width in %, whether the prediction lies inside the interval
widened by 1 % of the realized gain, and packets stored = published; per scenario, whether the
optimum realized more than every fixed speed. With `--diagnose`, each battery cycle of the
optimum's flight beside the model's: where it started (g, e), slots and reward from there to the
next start as the model expects them (`policies.exact.policy_check.flights`) and as flown, the
mock's swap time, and what is left once the swap's draw is replaced by its mean z.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from policies.artifacts.artifact import write_artifact
from policies.exact.policy_check import flights
from policies.exact.solver import solve_average
from policies.world.model import Model
from policies.world.scenario import Scenario, load

HELD_OUT = [str(Path(__file__).parent / "scenarios" / f"{name}.toml")
            for name in ("rect5", "six6", "triangle")]
WIDEN = 0.01
"""Issue 9: the prediction must lie in the realized interval widened by 1 %."""
HALF_WIDTH_LIMIT = 0.10


@dataclass(frozen=True)
class Flight:
    scenario: str
    policy: str
    summary: dict[str, Any]

    @property
    def predicted(self) -> float:
        return float(self.summary["expected_gain"])

    @property
    def realized(self) -> float:
        return float(self.summary["realized_gain"])

    @property
    def ci95(self) -> tuple[float, float] | None:
        ci = self.summary.get("realized_gain_ci95")
        return None if ci is None else (float(ci[0]), float(ci[1]))

    @property
    def half_width_fraction(self) -> float | None:
        ci = self.ci95
        return None if ci is None else (ci[1] - ci[0]) / 2.0 / abs(self.realized)

    @property
    def prediction_inside(self) -> bool:
        ci = self.ci95
        if ci is None:
            return False
        pad = WIDEN * abs(self.realized)
        return ci[0] - pad <= self.predicted <= ci[1] + pad

    @property
    def packets_agree(self) -> bool:
        return bool(self.summary["packets_stored"] == self.summary["packets_published"])


def optimum_artifact(scenario: Scenario, out: Path) -> Path:
    solution = solve_average(Model(scenario))
    return write_artifact(out / f"{scenario.name}-exact-average", scenario, solution.policy,
                          algorithm="exact-average", objective="average", hyperparameters={},
                          steps=None, seed=None)


def fly(scenario_source: str, policy: str, args: argparse.Namespace, out: Path) -> dict[str, Any] | None:
    """One `companion demo` flight; flown again (same seed: the same draws) if it did not end "done"
    (on a loaded machine the setpoint stream can starve past COM_OF_LOSS_T and PX4's failsafe takes
    the vehicle), at most `--retries` times, and said so."""
    command = [sys.executable, "-m", "companion", "demo", "--scenario", scenario_source, "--policy", policy,
               "--charges", str(args.charges), "--speedup", str(args.speedup), "--seed", str(args.seed),
               "--out", str(out), "--json"]
    for attempt in range(args.retries + 1):
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        lines = done.stdout.strip().splitlines()
        summary: dict[str, Any] = json.loads(lines[-1]) if lines and lines[-1].startswith("{") else {}
        if summary.get("outcome") == "done":
            summary["attempts"] = attempt + 1
            return summary
        print(f"  {policy}: outcome {summary.get('outcome', f'exit {done.returncode}')} "
              f"(attempt {attempt + 1}); stderr ends: {done.stderr.strip().splitlines()[-1:]}", flush=True)
    print(f"  {policy}: no flight ended done in {args.retries + 1} attempts: left out", flush=True)
    return None


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def diagnose(scenario: Scenario, actions: Any, summary: dict[str, Any], out: Path) -> list[dict[str, Any]]:
    """Each cycle as flown against the model's expectation from the state it started in."""
    model = Model(scenario)
    fl = flights(model, actions)
    records = {r["slot"]: r for r in read_jsonl(out / "slots.jsonl")}
    swaps = [e["slots"] for e in read_jsonl(out / "truth.jsonl")
             if e.get("kind") == "event" and e.get("event") == "battery_swapped"]
    z = scenario.charging.mean_slots
    rows = []
    for i, cycle in enumerate(summary["cycles"]):
        start = records.get(cycle["first_slot"], {})
        g, e = start.get("global_location"), start.get("energy")
        if g is None or e is None or not cycle["complete"]:
            continue
        swap = swaps[i] if i < len(swaps) else None
        slots = cycle["route_slots"] + cycle["away_slots"]
        rows.append({
            "cycle": i, "g": g, "e": e,
            "route_slots": cycle["route_slots"], "away_slots": cycle["away_slots"],
            "swap": swap, "slots_model": round(float(fl.slots[g, e]), 2),
            "slots_flown_swap_at_z": None if swap is None else slots - swap + z,
            "reward_model": round(float(fl.reward[g, e]), 1), "reward_flown": cycle["reward"],
        })
    return rows


def print_diagnosis(rows: list[dict[str, Any]]) -> None:
    print("  cycle  start (g, e)  route  away  swap  slots: model  flown (swap at z)  reward: model  flown")
    for r in rows:
        flown = "-" if r["slots_flown_swap_at_z"] is None else f"{r['slots_flown_swap_at_z']:.1f}"
        print(f"  {r['cycle']:>5}  ({r['g']:>3}, {r['e']:>3})    "
              f"{r['route_slots']:>5}  {r['away_slots']:>4}  "
              f"{r['swap'] if r['swap'] is not None else '-':>4}  {r['slots_model']:>12.2f}  {flown:>17}  "
              f"{r['reward_model']:>13.1f}  {r['reward_flown']:>5.1f}", flush=True)


def row(f: Flight) -> str:
    ci, hw = f.ci95, f.half_width_fraction
    ci_text = "-" if ci is None else f"[{ci[0]:.3f}, {ci[1]:.3f}]"
    hw_text = "-" if hw is None else f"{100 * hw:.1f}"
    s = f.summary
    return (f"{f.scenario:<20} {f.policy:<9} {f.predicted:>9.3f} {f.realized:>9.3f} {ci_text:>18} "
            f"{hw_text:>5} {'yes' if f.prediction_inside else 'NO':>6} {len(s['cycles']):>6} "
            f"{s['packets_stored']:>6}={s['packets_published']:<6} {'' if f.packets_agree else 'MISMATCH'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenarios", nargs="+", default=["paper", *HELD_OUT])
    parser.add_argument("--policies", nargs="+", metavar="NAME",
                        help="only these (optimum, fixed:0, ...; default all)")
    parser.add_argument("--charges", type=int, default=10)
    parser.add_argument("--speedup", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/bench/flight_vs_prediction"))
    parser.add_argument("--diagnose", action="store_true", help="the optimum's cycles against the model's")
    parser.add_argument("--retries", type=int, default=3, help="flights again after a failsafe (default 3)")
    parser.add_argument("--json", type=Path, help="also write every flight's summary to this file")
    args = parser.parse_args()

    print(f"{'scenario':<20} {'policy':<9} {'predicted':>9} {'realized':>9} {'95% interval':>18} "
          f"{'hw %':>5} {'inside':>6} {'cycles':>6} stored=published", flush=True)
    flights: list[Flight] = []
    verdicts: dict[str, bool] = {}
    started = time.monotonic()
    for source in args.scenarios:
        scenario = load(source)
        out = args.out / scenario.name
        out.mkdir(parents=True, exist_ok=True)
        optimum = optimum_artifact(scenario, out)
        policies = {"optimum": str(optimum)}
        policies |= {f"fixed:{level}": f"fixed:{level}" for level in range(scenario.A)}
        if args.policies:
            policies = {k: v for k, v in policies.items() if k in args.policies}
        flown: dict[str, Flight] = {}
        for name, policy in policies.items():
            summary = fly(source, policy, args, out / name.replace(":", "-"))
            if summary is None:
                continue
            flown[name] = Flight(scenario.name, name, summary)
            print(row(flown[name]), flush=True)
            if args.diagnose and name == "optimum":
                from policies.artifacts.artifact import read_artifact

                rows = diagnose(scenario, read_artifact(optimum, scenario).actions, summary, out / "optimum")
                summary["diagnosis"] = rows
                print_diagnosis(rows)
        fixed = [f.realized for name, f in flown.items() if name != "optimum"]
        if "optimum" in flown and len(fixed) == scenario.A:
            verdicts[scenario.name] = flown["optimum"].realized > max(fixed)
            print(f"{scenario.name:<20} optimum beats every fixed speed: "
                  f"{'yes' if verdicts[scenario.name] else 'NO'} "
                  f"({flown['optimum'].realized:.3f} vs best fixed {max(fixed):.3f})", flush=True)
        else:
            print(f"{scenario.name:<20} optimum against every fixed speed: not judged (a flight left out)")
        flights += flown.values()
    print(f"wall time {time.monotonic() - started:.0f} s; charges {args.charges}, speedup {args.speedup:g}, "
          f"seed {args.seed}")
    ok = [f.prediction_inside for f in flights if f.policy == "optimum"]
    hw_ok = [(f.half_width_fraction or 1.0) < HALF_WIDTH_LIMIT for f in flights if f.policy == "optimum"]
    print(f"optimum: prediction inside (±1 %) {sum(ok)}/{len(ok)}, "
          f"half-width < 10 % {sum(hw_ok)}/{len(hw_ok)}, "
          f"beats every fixed speed {sum(verdicts.values())}/{len(verdicts)}; packets stored = published "
          f"{sum(f.packets_agree for f in flights)}/{len(flights)}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()},
                                         "flights": [{**f.summary, "scenario": f.scenario, "policy": f.policy}
                                                     for f in flights],
                                         "optimum_beats_fixed": verdicts}, indent=1))


if __name__ == "__main__":
    main()
