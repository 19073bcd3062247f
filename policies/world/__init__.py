"""The world of the paper: the scenario, the MDP (`Model`), the route in the air, the batch simulator.

`policies.world.gym_env` (gymnasium) is imported on its own."""

from policies.world.model import Model
from policies.world.route import (
    Projection,
    RouteGeometry,
    battery_fraction_per_unit,
    energy_units,
    global_location,
)
from policies.world.scenario import Scenario, ScenarioError, from_dict, load, resolve, shipped
from policies.world.simulator import BatchSimulator, StepResult

__all__ = [
    "BatchSimulator", "Model", "Projection", "RouteGeometry", "Scenario", "ScenarioError", "StepResult",
    "battery_fraction_per_unit", "energy_units", "from_dict", "global_location", "load", "resolve",
    "shipped",
]
