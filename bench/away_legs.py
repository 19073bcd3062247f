"""Each charge of a `companion demo` against the flight world's slot counts, leg by leg.

    .venv/bin/python -m companion demo --scenario tiny --speedup 5 --json --out out/demo-tiny
    .venv/bin/python bench/away_legs.py out/demo-tiny --scenario tiny [--json]

Reads the companion's slot log (`slots.jsonl`) and the mock's ground truth (`truth.jsonl`) in the
demo's output directory. Per charge: the slots away (the depleted slot to the resume), the mock's
swap slots, away − swap against the model's `out_slots + back_slots` at that g
(`policies.world.flight.flight_away`, of the code run now), the out slot the vehicle docked
(disarmed) in, how many slots the back leg took from the slot boundary the swap ended on, and on that
leg the times after the swap of the arm, the TAKEOFF mode and the takeoff (autopilot seconds).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from policies.world.flight import flight_away
from policies.world.scenario import load


def read_lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def charges(out: Path, scenario_name: str) -> list[dict[str, Any]]:
    scenario = load(scenario_name)
    slot_s = scenario.uav.slot_s
    away = flight_away(scenario)
    slots = [r for r in read_lines(out / "slots.jsonl") if "kind" in r]
    events = [r for r in read_lines(out / "truth.jsonl") if r["kind"] == "event"]

    def first(name: str, after: float, before: float) -> dict[str, Any] | None:
        return next((e for e in events if e["event"] == name and after <= e["t"] <= before), None)

    rows = []
    for i, record in enumerate(slots):
        if record["kind"] != "depleted":
            continue
        k, g = record["slot"], record["global_location"]
        later = slots[i + 1:]
        back = next((r for r in later if r["kind"] != "away"), None)
        aways = [r for r in later if r["kind"] == "away"]
        # The flight's last charge ends it on resuming: the slot after its last away slot.
        resume = back["slot"] if back is not None else (aways[-1]["slot"] + 1 if aways else k + 1)
        swap = first("battery_swapped", k * slot_s, resume * slot_s)
        docked = first("disarmed", k * slot_s, resume * slot_s)  # landed and disarmed: the station docks it
        if swap is None or docked is None:
            continue
        armed = first("armed", swap["t"], resume * slot_s)
        took_off = first("takeoff_detected", swap["t"], resume * slot_s)
        takeoff_mode = next((e for e in events if e["event"] == "mode" and e["to"] == "TAKEOFF"
                             and swap["t"] <= e["t"] <= resume * slot_s), None)
        rows.append({
            "slot": k, "g": g, "away_slots": resume - k, "swap_slots": swap["slots"],
            "away_minus_swap": resume - k - swap["slots"],
            "model_out_slots": int(away.out_slots[g]), "model_back_slots": int(away.back_slots[g]),
            "docked_out_slot": math.floor(docked["t"] / slot_s) - k + 1,
            "back_slots": resume - round(swap["t"] / slot_s),
            "armed_after_swap_s": None if armed is None else round(armed["t"] - swap["t"], 2),
            "takeoff_mode_after_swap_s": (None if takeoff_mode is None
                                          else round(takeoff_mode["t"] - swap["t"], 2)),
            "takeoff_after_swap_s": None if took_off is None else round(took_off["t"] - swap["t"], 2),
        })
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="a `companion demo --out` directory")
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = charges(args.out, args.scenario)
    if args.json:
        print(json.dumps(rows))
        return 0
    for r in rows:
        print(f"slot {r['slot']} g={r['g']}: away {r['away_slots']} − swap {r['swap_slots']} = "
              f"{r['away_minus_swap']} (model out {r['model_out_slots']} + back {r['model_back_slots']} = "
              f"{r['model_out_slots'] + r['model_back_slots']}); docked in out slot {r['docked_out_slot']}; "
              f"back leg {r['back_slots']} slots; after the swap: armed {r['armed_after_swap_s']} s, "
              f"TAKEOFF {r['takeoff_mode_after_swap_s']} s, takeoff {r['takeoff_after_swap_s']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
