"""Re-planning from estimates: the believed world for an exploration rule, and its exact optimum.

`believed_world` is the prior scenario with the estimator's swap time (and, with `learn_energy`, its
energy per level; `policies.estimate.calibrated`) and p chosen by the exploration rule:

- `certainty` (certainty equivalence): p = the posterior mean;
- `optimism`: p = the upper end of each cell's credible interval (optimism in the face of
  uncertainty: a cell believed richer is flown slower, hence observed more);
- `sampling` (posterior / Thompson sampling): p drawn from each cell's Beta posterior.

`replan` solves the believed world's average-reward optimum exactly (`policies.exact.solver`) and
says what it predicts, in the world the table is flown in (`world`: the flight world, as the companion
flies it, by default; the model-world studies of `policies.adapt.ModelFlight` use the paper's).
docs/adaptive.md gives the measurement that chose the companion's rule.
"""

from __future__ import annotations

import random
import time
from dataclasses import dataclass
from typing import Any, Literal

from policies.estimate import Estimates, FlightEstimator, calibrated
from policies.exact.evaluation import exact_figures
from policies.exact.solver import solve_average
from policies.world.model import FLIGHT, IntArray, Model, World
from policies.world.scenario import Scenario, from_dict

Rule = Literal["certainty", "optimism", "sampling"]
RULES: tuple[Rule, ...] = ("certainty", "optimism", "sampling")
DEFAULT_RULE: Rule = "certainty"



def solve_optimum(scenario: Scenario, world: World = FLIGHT) -> IntArray:
    """The average-reward optimum of `scenario` in `world`: a table actions[g, e]."""
    return solve_average(Model(scenario, world)).policy


def exact_gain(scenario: Scenario, actions: IntArray, world: World = FLIGHT) -> float:
    """The exact long-run gain of a table in `scenario`'s `world`."""
    return exact_figures(scenario, actions, world).gain


@dataclass(frozen=True)
class Plan:
    """A table to fly, the world it was solved for, and what it predicts there."""

    actions: IntArray
    world: Scenario
    predicted_gain: float
    """Exact gain of `actions` in `world` (the believed scenario) as flown in `flown_in`."""
    rule: Rule
    estimates: Estimates
    cpu_s: float
    """CPU seconds of the solve and its evaluation (the thread's own time)."""
    wall_s: float
    flown_in: World = FLIGHT
    """The world the table was solved and is judged in (`policies.world.model.World`)."""

    def event(self) -> dict[str, Any]:
        """What a policy change tells the world (the companion's `policy_update` MQTT event)."""
        e = self.estimates
        return {
            "rule": self.rule,
            "world": self.flown_in,
            "predicted_gain": round(self.predicted_gain, 6),
            "p_estimate": [round(p, 6) for p in e.p],
            "p_interval": [[round(lo, 6), round(hi, 6)] for lo, hi in e.p_interval],
            "p_planned": [round(p, 6) for p in self.world.iot.p],
            "cell_slots": [c.slots for c in e.cells],
            "away_slots": _running(e.away_slots),
            "swap_slots": _running(e.swap_slots),
            "energy_per_slot": [_running(x) for x in e.energy],
            "charging_mean_slots": round(self.world.charging.mean_slots, 6),
            "energy_cost": list(self.world.uav.energy_cost),
            "excluded": e.excluded,
            "cpu_s": round(self.cpu_s, 4),
        }


def _running(x: Any) -> dict[str, Any]:
    return {"mean": round(x.mean, 6), "low": None if x.low is None else round(x.low, 6),
            "high": None if x.high is None else round(x.high, 6), "samples": x.samples}


def believed_world(prior: Scenario, estimator: FlightEstimator, rule: Rule, rng: random.Random, *,
                   learn_energy: bool = False) -> Scenario:
    estimates = estimator.estimates()
    world = calibrated(prior, estimates, name=f"{prior.name}-believed", learn_energy=learn_energy)
    if rule == "certainty":
        return world
    if rule == "optimism":
        p = [c.high for c in estimates.cells]
    elif rule == "sampling":
        p = [rng.betavariate(a, b) for a, b in estimator.posterior()]
    else:
        raise ValueError(f"unknown exploration rule {rule!r} (expected one of {', '.join(RULES)})")
    d = world.to_dict()
    d["iot"]["p"] = [min(max(float(x), 0.0), 1.0) for x in p]
    return from_dict(d, source=world.source)


def replan(prior: Scenario, estimator: FlightEstimator, rule: Rule = DEFAULT_RULE, *,
           rng: random.Random | None = None, learn_energy: bool = False, world: World = FLIGHT) -> Plan:
    """The believed scenario's exact optimum in `world`, and its exact gain there (call it in a
    worker: on `paper`'s flight world it takes a few tenths of a second of CPU; bench/replan_cost.py).
    The estimator must read the time away in the same world (`FlightEstimator.world`): its swap time
    is what `world` calls z."""
    if estimator.world != world:
        raise ValueError(f"re-plan in the {world} world from estimates of the time away in the "
                         f"{estimator.world} world: their swap times differ")
    cpu, wall = time.thread_time(), time.perf_counter()
    believed = believed_world(prior, estimator, rule, rng or random.Random(0), learn_energy=learn_energy)
    actions = solve_optimum(believed, world)
    gain = exact_gain(believed, actions, world)
    return Plan(actions, believed, gain, rule, estimator.estimates(), time.thread_time() - cpu,
                time.perf_counter() - wall, world)
