"""Flying the model world slot by slot, writing the slot log the companion would write.

For the exploration study and tests: no autopilot, no broker, only the MDP of `policies.world.model`
(K_c Bernoulli(p_c) packets per slot, e − m_a, k_a locations ahead, CH(g) for a geometric number of
slots of mean z after the depleted slot). The draws are keyed by (seed, battery cycle, slot on that
battery), as the mock's are, so that policies flown with one seed see common random numbers. The
records have the companion's slot-log shape (`policies.estimate`): the estimator cannot tell them
from a flight's.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from policies.estimate import PACKETS_KIND
from policies.world.model import IntArray
from policies.world.scenario import Scenario


@dataclass
class Cycle:
    """One battery cycle: its records, its reward, its slots (the depleted one and away included)."""

    records: list[dict[str, Any]] = field(default_factory=list)
    reward: float = 0.0
    slots: int = 0
    route_slots: int = 0
    packets: int = 0


class ModelFlight:
    def __init__(self, world: Scenario, seed: int) -> None:
        self.world = world
        self.seed = seed
        self.cycles = 0
        self.g = 0
        self.slot = 0

    def fly_cycle(self, actions: IntArray, retable: Callable[[list[dict[str, Any]]], IntArray | None]
                  | None = None) -> Cycle:
        """From (g, E) on the route to the slot the route resumes after the next charge.

        `retable`, when given, is asked after each route slot (with the cycle's records so far)
        for a table to fly from the next slot on (None: keep the current one).
        """
        s = self.world
        table = actions.tolist()
        cycle = Cycle()
        e = s.E
        on_battery = 0
        while e > 0:
            rng = random.Random(f"{self.seed}:{self.cycles}:{on_battery}")
            on_battery += 1
            a = int(table[self.g][e])
            c = s.cell_of(self.g)
            cycle.records.append({"slot": self.slot, "kind": "route", "global_location": self.g, "cell": c,
                                  "location": self.g % s.L, "energy": e, "speed_level": a, "faults": []})
            d = sum(rng.random() < s.iot.p[c] for _ in range(s.iot.nodes_per_cell[c]))
            cycle.records.append({"kind": PACKETS_KIND, "slot": self.slot, "packets": d, "other_cells": 0,
                                  "complete": True})
            cycle.reward += s.reward.omega + s.reward.w1 * d - s.reward.w2 * s.uav.energy_cost[a]
            cycle.route_slots += 1
            cycle.packets += d
            e = max(e - s.uav.energy_cost[a], 0)
            self.g = (self.g + s.advance[a]) % s.G
            self.slot += 1
            if retable is not None and e > 0:
                new = retable(cycle.records)
                if new is not None:
                    table = new.tolist()
        cycle.records.append({"slot": self.slot, "kind": "depleted", "global_location": self.g, "energy": 0})
        self.slot += 1
        rng = random.Random(f"{self.seed}:{self.cycles}:swap")
        self.cycles += 1
        while True:  # CH(g): the swap ends each slot with probability 1/z
            cycle.records.append({"slot": self.slot, "kind": "away"})
            self.slot += 1
            if rng.random() < 1.0 / s.z:
                break
        cycle.slots = cycle.route_slots + 1 + sum(r["kind"] == "away" for r in cycle.records)
        return cycle
