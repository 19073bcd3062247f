"""Learners run over several seeds and judged by the exact evaluator: IQM and bootstrap intervals.

An *agent* is a way of making a policy from (scenario, steps, seed): D3QL and tabular Q-learning,
each with the paper's discounted objective or the average-reward one. Every run's greedy policy
is evaluated exactly (`policies.exact.evaluation.exact_figures`) and set against the exact optima:
the fraction of the optimal gain, and the fraction of the optimal discounted value at the start.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from policies.exact.evaluation import Figures, exact_figures
from policies.exact.solver import solve_average, solve_discounted
from policies.learn import qlearning
from policies.learn.d3ql_config import D3QLConfig, Objective
from policies.study.seed_statistics import Estimate, bootstrap_iqm
from policies.world.model import DEFAULT_WORLD, IntArray, Model, World
from policies.world.scenario import Scenario

Learner = Callable[[Scenario, int, int, World], IntArray]

AVERAGE_GAMMA = D3QLConfig().average_gamma
"""Q-learning's average mode uses the same discount near 1 as D3QL's."""


def _d3ql(objective: Objective) -> Learner:
    def learn(scenario: Scenario, steps: int, seed: int, world: World) -> IntArray:
        from policies.learn import d3ql  # torch is imported only when a network is trained

        return d3ql.train(scenario, steps, seed, D3QLConfig(objective=objective), world=world).actions

    return learn


def _qlearning(gamma: float | None) -> Learner:
    def learn(scenario: Scenario, steps: int, seed: int, world: World) -> IntArray:
        config = qlearning.QLearningConfig(gamma=gamma)
        return qlearning.train(scenario, steps, seed, config, progress=False, world=world).policy

    return learn


AGENTS: dict[str, Learner] = {
    "d3ql": _d3ql("discounted"),
    "d3ql-average": _d3ql("average"),
    "qlearning": _qlearning(None),
    "qlearning-average": _qlearning(AVERAGE_GAMMA),
}
"""Agent name → learner. `-average`: the average-reward mode (γ = 0.99; D3QL also centres rewards)."""


@dataclass(frozen=True)
class Optima:
    gain: float
    """The optimal gain (average-reward optimum)."""
    value_start: float
    """The optimal discounted value at the start state, with the scenario's γ."""

    @classmethod
    def of(cls, scenario: Scenario, world: World = DEFAULT_WORLD) -> Optima:
        model = Model(scenario, world)
        value = exact_figures(scenario, solve_discounted(model).policy, world).value_start
        return cls(solve_average(model).gain, value)


@dataclass(frozen=True)
class AgentSummary:
    agent: str
    seeds: tuple[int, ...]
    figures: tuple[Figures, ...] = field(repr=False)
    gain: Estimate
    gain_fraction: Estimate
    value_fraction: Estimate

    def to_dict(self) -> dict[str, Any]:
        return {
            "agent": self.agent,
            "seeds": list(self.seeds),
            "gain": self.gain.__dict__,
            "fraction_of_optimal_gain": self.gain_fraction.__dict__,
            "fraction_of_optimal_value_start": self.value_fraction.__dict__,
            "runs": [f.to_dict() for f in self.figures],
        }


def summarize(agent: str, seeds: Sequence[int], figures: Sequence[Figures], optima: Optima) -> AgentSummary:
    return AgentSummary(
        agent,
        tuple(seeds),
        tuple(figures),
        bootstrap_iqm([f.gain for f in figures]),
        bootstrap_iqm([f.gain / optima.gain for f in figures]),
        bootstrap_iqm([f.value_start / optima.value_start for f in figures]),
    )


def compare(scenario: Scenario, agents: Sequence[str], seeds: Sequence[int], steps: int,
            on_run: Callable[[str, int, Figures], None] | None = None,
            world: World = DEFAULT_WORLD) -> tuple[Optima, list[AgentSummary]]:
    """Run every agent from every seed for `steps` environment steps in `world`; summarize each agent."""
    unknown = [a for a in agents if a not in AGENTS]
    if unknown:
        raise ValueError(f"unknown agent(s) {', '.join(unknown)}; known: {', '.join(AGENTS)}")
    optima = Optima.of(scenario, world)
    out = []
    for agent in agents:
        figures = []
        for seed in seeds:
            f = exact_figures(scenario, AGENTS[agent](scenario, steps, seed, world), world)
            figures.append(f)
            if on_run is not None:
                on_run(agent, seed, f)
        out.append(summarize(agent, seeds, figures, optima))
    return optima, out
