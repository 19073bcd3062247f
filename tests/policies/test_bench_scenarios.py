"""The benches' held-out worlds (bench/scenarios/): each loads, validates and builds its flight world;
the two made for the adaptive flight bench keep the property they were made for (docs/adaptive.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from policies.adapt import exact_gain, rotated_rates, solve_optimum
from policies.exact.baselines import fixed_speed
from policies.world.model import FLIGHT, Model
from policies.world.scenario import load

BENCH_SCENARIOS = Path(__file__).resolve().parents[2] / "bench" / "scenarios"
FILES = sorted(BENCH_SCENARIOS.glob("*.toml"))


def test_the_bench_scenarios_are_there() -> None:
    names = {f.stem for f in FILES}
    assert {"rect5", "six6", "triangle", "square4", "corridor6"} <= names


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_each_bench_scenario_loads_and_builds_its_flight_world(path: Path) -> None:
    scenario = load(path)
    assert scenario.name == path.stem
    model = Model(scenario, FLIGHT)
    assert model.n_states > scenario.G * (scenario.E + 1)  # the away chains are there
    assert (model.reserve < model.return_energy).all()  # from every location there is room to fly


@pytest.mark.parametrize("name", ["square4", "corridor6"])
def test_where_the_belief_matters_in_the_flight_world(name: str) -> None:
    """The rotated belief's optimum earns at most 0.90 of the true flight world's optimum, and the
    optimum beats every fixed speed by at least 5%: a wrong p costs what an adaptive flight can show."""
    true = load(BENCH_SCENARIOS / f"{name}.toml")
    best = exact_gain(true, solve_optimum(true, FLIGHT), FLIGHT)
    believed = solve_optimum(rotated_rates(true), FLIGHT)
    assert exact_gain(true, believed, FLIGHT) <= 0.90 * best
    for level in range(true.A):
        assert exact_gain(true, fixed_speed(true, level), FLIGHT) * 1.05 <= best
