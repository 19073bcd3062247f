"""The shipped policies: load against their world, their networks give their tables, and they are remade."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policies import pretrained
from policies.artifacts.artifact import read_artifact
from policies.commands.pretrain import SHIPPED
from policies.exact.solver import solve_average
from policies.learn import d3ql
from policies.world.model import FLIGHT, PAPER, Model
from policies.world.scenario import load


@pytest.mark.parametrize("entry", SHIPPED, ids=lambda e: e.name)
def test_shipped_policy_loads_and_its_network_gives_its_table(entry):
    scenario = load(entry.scenario)
    artifact = read_artifact(pretrained.path(entry.scenario, "d3ql", entry.objective, entry.world), scenario)
    assert (artifact.algorithm, artifact.objective, artifact.world) == ("d3ql", entry.objective, entry.world)
    assert artifact.manifest["steps"] >= entry.steps
    network = d3ql.network_from_weights(artifact.weights, scenario.A)
    assert np.array_equal(d3ql.greedy_actions(network, scenario), artifact.actions)


@pytest.mark.parametrize("world", [FLIGHT, PAPER])
def test_shipped_average_policy_on_paper_is_near_the_optimal_gain(world):
    scenario = load("paper")
    artifact = read_artifact(pretrained.path("paper", world=world), scenario)
    assert artifact.world == world
    assert artifact.manifest["figures"]["gain"] >= 0.995 * solve_average(Model(scenario, world)).gain


SHIPPED_ON = "AVX512"
"""The vector width of the machine the shipped policies were trained on (`policies pretrain`, torch
2.13 CPU, MKL). Another width rounds the matrix products differently and trains another network from
the same seed: on an AVX2 machine the remade tiny table differs in a few states. That the code still
trains as it did there is `test_d3ql_identity`'s, pinned for both widths."""


def test_shipped_tiny_policy_is_remade_bit_for_bit():
    capability = torch.backends.cpu.get_cpu_capability()
    if capability != SHIPPED_ON:
        pytest.skip(f"the shipped policies were trained on {SHIPPED_ON}; this CPU is {capability}")
    entry = next(e for e in SHIPPED if e.scenario == "tiny" and e.objective == "discounted")
    scenario = load("tiny")
    artifact = read_artifact(pretrained.path("tiny", "d3ql", "discounted", PAPER), scenario)
    config = d3ql.D3QLConfig(objective="discounted", n_envs=entry.n_envs)
    assert artifact.manifest["hyperparameters"]["learning_rate"] == config.learning_rate
    again = d3ql.train(scenario, entry.steps, artifact.manifest["seed"], config, world=PAPER)
    assert np.array_equal(again.actions, artifact.actions)
    assert all(np.array_equal(again.weights[k], artifact.weights[k]) for k in artifact.weights)
