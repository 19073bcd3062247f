"""Adaptive flight: re-planning exactly from the flight's own estimates (docs/adaptive.md)."""

from policies.adapt.model_flight import Cycle, ModelFlight
from policies.adapt.priors import rotated_rates
from policies.adapt.replan import (
    DEFAULT_RULE,
    RULES,
    Plan,
    Rule,
    believed_world,
    exact_gain,
    replan,
    solve_optimum,
)

__all__ = ["DEFAULT_RULE", "RULES", "Cycle", "ModelFlight", "Plan", "Rule", "believed_world", "exact_gain",
           "replan", "rotated_rates", "solve_optimum"]
