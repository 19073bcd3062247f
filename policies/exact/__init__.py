"""Exact answers: the optimal policies (value iteration), a policy's exact figures (renewal-reward
in closed form), the fixed-speed baselines."""

from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import Figures, MonteCarloEstimate, exact_figures, model_of, monte_carlo
from policies.exact.policy_check import Flights, PolicyError, check_policy, flights
from policies.exact.solver import (
    AverageSolution,
    DiscountedSolution,
    SolverError,
    solve_average,
    solve_discounted,
)

__all__ = [
    "AverageSolution", "DiscountedSolution", "Figures", "Flights", "MonteCarloEstimate", "PolicyError",
    "SolverError", "check_policy", "exact_figures", "fixed_speed", "flights", "model_of", "monte_carlo",
    "solve_average", "solve_discounted",
]
