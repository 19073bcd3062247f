"""What the mock drew against what the companion counted, per cell, from a flight's directory.

A `companion demo` directory holds the mock's ground truth (`truth.jsonl`: per slot its cell, where
it really was, and the packets it drew there) and the companion's slot log (`slots.jsonl`: the cell
it read for each route slot, its measured along-track position, and the slot's packet count). Printed:

- per cell, the mock's draws over the route (slots, packets, frequency = packets / (K · slots)): the
  frequency an estimator fed exactly those draws would find, so an estimate's error splits into
  the draws' luck (this frequency − p) and what the pipeline did (estimate − this frequency);
- the route slots whose cell the mock and the companion disagree on (by (mock cell, companion
  cell)), how many of them carried no packet of any cell (a clean zero for the companion's cell
  unless excluded; only flights with --adapt log packet counts), and how many the estimator's
  boundary rule (`at_cell_boundary`) excludes.

    python bench/drawn_vs_counted.py OUT/corridor6/adaptive --scenario bench/scenarios/corridor6.toml
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path
from typing import Any

from policies.estimate import FlightEstimator
from policies.world.scenario import load


def lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("flight", type=Path, help="a companion demo --out directory")
    parser.add_argument("--scenario", required=True, help="the world the mock flew (--world)")
    args = parser.parse_args()
    true = load(args.scenario)
    truth = {r["slot"]: r for r in lines(args.flight / "truth.jsonl") if r.get("kind") == "slot"}
    log = lines(args.flight / "slots.jsonl")
    route = {r["slot"]: r for r in log if r.get("kind") == "route"}
    counts = {r["slot"]: r for r in log if r.get("kind") == "packets"}
    slots, drawn = Counter[int](), Counter[int]()
    for t in truth.values():
        if t["over_route"]:
            slots[t["cell"]] += 1
            drawn[t["cell"]] += t["packets_slot"]
    rule = FlightEstimator(true)
    disagree, clean_zero, flagged = Counter[str](), Counter[str](), Counter[str]()
    for k, r in sorted(route.items()):
        t, c = truth.get(k), counts.get(k)
        if t is None or not t["over_route"] or t["cell"] == r["cell"]:
            continue
        key = f"{t['cell']}->{r['cell']}"
        disagree[key] += 1
        clean_zero[key] += c is not None and c["packets"] == 0 and c["other_cells"] == 0
        flagged[key] += rule.at_cell_boundary(r["cell"], r.get("along_m"))
    print(json.dumps({
        "p_true": list(true.iot.p),
        "mock_slots_over_route": [slots[c] for c in range(true.N)],
        "mock_drawn_packets": [drawn[c] for c in range(true.N)],
        "mock_drawn_frequency": [round(drawn[c] / (true.iot.nodes_per_cell[c] * slots[c]), 4) if slots[c]
                                 else None for c in range(true.N)],
        "cell_disagreements_mock_to_companion": dict(disagree),
        "of_which_clean_zero": dict(clean_zero),
        "of_which_at_cell_boundary": dict(flagged),
    }))


if __name__ == "__main__":
    main()
