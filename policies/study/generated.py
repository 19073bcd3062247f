"""Generated scenarios: worlds no hyperparameter was tuned on, for held-out measurements.

`six_cell(seed)` is the held-out world of issue 14: six cells, γ = 0.95, and speed costs equal to
the locations advanced, so that `g + e` stays fixed within a battery and the decision states split
into `G` chains, only one of which holds the start state (0, E). `random_scenario(rng)` draws a
world from a wide family (cell counts, p, nodes, costs, speeds, z, γ), for the D3QL suite
(`bench/d3ql_suite.py`). Both go through `policies.world.scenario.from_dict`, so every generated
world is validated like a scenario file.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from policies.world.scenario import Scenario, from_dict


def _scenario(name: str, cells: int, locations: int, p: list[float], nodes: list[int], advance: list[int],
              cost: list[int], battery: int, z: float, gamma: float, omega: float = 15.0) -> Scenario:
    step = 5.0
    data: dict[str, Any] = {
        "name": name,
        "route": {"cells": cells, "cell_length_m": step * locations, "location_step_m": step},
        "iot": {"p": p, "nodes_per_cell": nodes},
        "uav": {"slot_s": 1.0, "speeds_mps": [step * k for k in advance], "energy_cost": cost,
                "battery_units": battery},
        "reward": {"omega": omega, "w1": 1.0, "w2": 0.5},
        "charging": {"mean_slots": z},
        "learning": {"gamma": gamma},
    }
    return from_dict(data, source=f"<generated {name}>")


def six_cell(seed: int = 0) -> Scenario:
    """Six cells of 10 locations, speeds advancing 1, 2, 3 locations for 1, 2, 3 energy units, γ = 0.95."""
    rng = np.random.default_rng(seed)
    p = [round(float(x), 2) for x in rng.uniform(0.05, 0.7, size=6)]
    nodes = [int(k) for k in rng.integers(6, 20, size=6)]
    return _scenario(f"six-cell-{seed}", 6, 10, p, nodes, [1, 2, 3], [1, 2, 3], battery=150, z=10.0,
                     gamma=0.95)


def random_scenario(rng: np.random.Generator, name: str = "generated") -> Scenario:
    """A world drawn from a wide family; every draw is a valid scenario."""
    cells = int(rng.integers(2, 7))
    locations = int(rng.choice([4, 6, 8, 10, 12]))
    levels = int(rng.integers(2, 5))
    advance = sorted(int(k) for k in rng.choice(np.arange(1, 5), size=levels, replace=False))
    if rng.random() < 0.5:
        cost = list(advance)  # the chained kind: g + e fixed within a battery
    else:
        steps = rng.integers(1, 3, size=levels)
        cost = [int(c) for c in np.cumsum(steps) + int(rng.integers(0, 2))]
    p = [round(float(x), 2) for x in rng.uniform(0.02, 0.8, size=cells)]
    nodes = [int(k) for k in rng.integers(2, 24, size=cells)]
    battery = int(rng.integers(30, 160))
    z = round(float(rng.uniform(2.0, 30.0)), 1)
    gamma = round(float(rng.uniform(0.85, 0.97)), 3)
    omega = round(float(rng.uniform(5.0, 20.0)), 1)
    return _scenario(name, cells, locations, p, nodes, advance, cost, battery, z, gamma, omega)


def suite(count: int, seed: int = 0) -> list[Scenario]:
    """`count` generated worlds from one seed: `generated-<seed>-<i>`."""
    rng = np.random.default_rng(seed)
    return [random_scenario(rng, f"generated-{seed}-{i}") for i in range(count)]
