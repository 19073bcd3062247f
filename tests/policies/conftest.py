"""Shared worlds for the policies tests: the shipped scenarios and hand-made tiny ones."""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from policies.world.model import FloatArray, IntArray, Model
from policies.world.scenario import Scenario, from_dict, load


def micro_dict(**changes: Any) -> dict[str, Any]:
    """A world small enough for brute force: 3 global locations, battery of 4, two speeds."""
    d: dict[str, Any] = {
        "name": "micro",
        "route": {"cells": 3, "cell_length_m": 5.0, "location_step_m": 5.0},
        "iot": {"p": [0.1, 0.7, 0.3], "nodes_per_cell": [4, 6, 2]},
        "uav": {"slot_s": 1.0, "speeds_mps": [5.0, 10.0], "energy_cost": [1, 2], "battery_units": 4},
        "reward": {"omega": 3.0, "w1": 1.0, "w2": 0.5},
        "charging": {"mean_slots": 2.0},
        "learning": {"gamma": 0.8},
    }
    d = copy.deepcopy(d)
    for dotted, value in changes.items():
        table, _, key = dotted.partition("__")
        if key:
            d[table][key] = value
        else:
            d[table] = value
    return d


def _micro(**changes: Any) -> Scenario:
    return from_dict(micro_dict(**changes), source="micro")


MicroFactory = Callable[..., Scenario]


@pytest.fixture(scope="session")
def micro() -> MicroFactory:
    """Build the micro world, with changes given as `table__key=value`."""
    return _micro


@pytest.fixture(scope="session")
def micro_data() -> Callable[..., dict[str, Any]]:
    """The micro world as TOML-shaped data, with changes given as `table__key=value`."""
    return micro_dict


@pytest.fixture(scope="session")
def paper() -> Scenario:
    return load("paper")


@pytest.fixture(scope="session")
def tiny() -> Scenario:
    return load("tiny")


def dense_chain(model: Model, policy: IntArray) -> tuple[FloatArray, FloatArray]:
    """The policy's Markov chain written out state by state, independently of `policies.exact.policy_check`.

    Returns the transition matrix P (n, n) and the expected reward r (n,).
    """
    n = model.n_states
    P = np.zeros((n, n))
    r = np.zeros(n)
    sc = model.scenario
    for g in range(model.G):
        cell = g // sc.L
        for e in range(model.E + 1):
            s = model.flying(g, e)
            if e == 0:
                P[s, model.charging(g)] = 1.0
                continue
            a = int(policy[g, e])
            m = sc.uav.energy_cost[a]
            k = sc.advance[a]
            P[s, model.flying((g + k) % model.G, max(e - m, 0))] = 1.0
            mean_d = sc.iot.nodes_per_cell[cell] * sc.iot.p[cell]
            r[s] = sc.reward.omega + sc.reward.w1 * mean_d - sc.reward.w2 * m
        c = model.charging(g)
        P[c, model.flying(g, model.E)] = 1.0 / sc.z
        P[c, c] = 1.0 - 1.0 / sc.z
    return P, r


def dense_gain(model: Model, policy: IntArray) -> float:
    """Long-run reward per slot from the start state: the limit distribution by power iteration."""
    P, r = dense_chain(model, policy)
    lazy = 0.5 * (P + np.eye(len(r)))  # same limit distribution, no periodicity
    dist = np.zeros(len(r))
    dist[model.start_state] = 1.0
    for _ in range(200_000):
        new = dist @ lazy
        if np.abs(new - dist).sum() < 1e-14:
            break
        dist = new
    return float(dist @ r)


@pytest.fixture(scope="session")
def dense() -> tuple[Callable[..., tuple[FloatArray, FloatArray]], Callable[..., float]]:
    """(dense_chain, dense_gain): the chain of a policy built entry by entry, for cross-checks."""
    return dense_chain, dense_gain
