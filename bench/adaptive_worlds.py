"""Does the belief about p matter in a world's flight world? Exact figures, before any flight.

For each scenario (the true world), all exact, in the flight world (docs/flight-world.md), the
world the companion flies and `bench/adaptive_flight.py` judges in:

- the true optimum's gain (`policies.adapt.solve_optimum`, `exact_gain`);
- the ratio to it of the optimum of the belief with the cells' rates rotated by one (the prior of
  `bench/adaptive_flight.py`) and of a uniform belief (every cell at the mean p), flown in the true
  world: "the exact ratio of the table flown" of the bench's first cycle;
- the ratio of every fixed speed (as flown: capped at the corners);
- the route slots per cell and level flown in the second battery cycle (the first from a return
  point) of the true optimum and of the rotated belief's optimum;
- the slots each cell would be observed in over CYCLES battery cycles (the first with the rotated
  belief's table, the rest with the true optimum's: an adaptive flight that converged after one)
  and the standard error sqrt(p(1-p)/(K·slots)) of a cell's estimate after them.

    python bench/adaptive_worlds.py                       # rect5, six6, square4, corridor6
    python bench/adaptive_worlds.py --scenario bench/scenarios/square4.toml
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from policies.adapt import exact_gain, rotated_rates, solve_optimum
from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import model_of
from policies.world.model import FLIGHT, IntArray
from policies.world.scenario import Scenario, from_dict, load

SCENARIOS = ("bench/scenarios/rect5.toml", "bench/scenarios/six6.toml",
             "bench/scenarios/square4.toml", "bench/scenarios/corridor6.toml")


def uniform_rates(scenario: Scenario) -> Scenario:
    """The same world believed uniform: every cell at the mean of the cells' p."""
    d = scenario.to_dict()
    mean = sum(scenario.iot.p) / scenario.N
    d["iot"]["p"] = [mean] * scenario.N
    d["name"] = f"{scenario.name}-uniform"
    return from_dict(d, source=f"{scenario.source} (rates uniform)")


def cycle_slots(scenario: Scenario, tables: list[IntArray]) -> list[list[list[int]]]:
    """Route slots per cell and level flown, [cycle][cell][level], of battery cycle i flown with
    `tables[i]` in `scenario`'s flight world, from the start state (0, E), each cycle resuming where
    the one before left (deterministic: only the swap's length and the packets are random)."""
    m = model_of(scenario, FLIGHT)
    g, e = 0, scenario.E
    out = []
    for actions in tables:
        counts = np.zeros((scenario.N, scenario.A), dtype=np.int64)
        while m.flies[g, e, actions[g, e]]:
            a = int(actions[g, e])
            counts[g // scenario.L, int(m.flown_level[g, a])] += 1
            g, e = (g + int(m.flown_advance[g, a])) % scenario.G, e - int(m.flown_cost[g, a])
        e = int(m.return_energy[g])
        out.append([[int(x) for x in row] for row in counts])
    return out


def figures(true: Scenario, cycles: int) -> dict[str, Any]:
    optimum = solve_optimum(true, FLIGHT)
    best = exact_gain(true, optimum, FLIGHT)
    rotated = solve_optimum(rotated_rates(true), FLIGHT)
    uniform = solve_optimum(uniform_rates(true), FLIGHT)
    m = model_of(true, FLIGHT)
    flown_opt = cycle_slots(true, [optimum] * 2)[1]
    flown_rot = cycle_slots(true, [rotated] * 2)[1]
    adaptive = cycle_slots(true, [rotated] + [optimum] * (cycles - 1))
    slots = [sum(sum(cycle[c]) for cycle in adaptive) for c in range(true.N)]
    se = [math.sqrt(p * (1 - p) / (k * n)) if n else math.inf
          for p, k, n in zip(true.iot.p, true.iot.nodes_per_cell, slots, strict=True)]
    return {
        "scenario": true.name,
        "states": m.n_states,
        "optimum_gain": round(best, 4),
        "rotated_prior_ratio": round(exact_gain(true, rotated, FLIGHT) / best, 4),
        "uniform_prior_ratio": round(exact_gain(true, uniform, FLIGHT) / best, 4),
        "fixed_ratio": [round(exact_gain(true, fixed_speed(true, a), FLIGHT) / best, 4)
                        for a in range(true.A)],
        "away_deterministic_slots": [int((m.out_slots + m.back_slots).min()),
                                     int((m.out_slots + m.back_slots).max())],
        "optimum_cycle_slots_by_cell_level": flown_opt,
        "rotated_cycle_slots_by_cell_level": flown_rot,
        f"cell_slots_after_{cycles}_cycles": slots,
        f"cell_se_after_{cycles}_cycles": [round(x, 4) for x in se],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", action="append",
                        help="true world (repeatable; default: the four held-out routes)")
    parser.add_argument("--cycles", type=int, default=12)
    args = parser.parse_args()
    for name in args.scenario or SCENARIOS:
        print(json.dumps(figures(load(name), args.cycles)), flush=True)


if __name__ == "__main__":
    main()
