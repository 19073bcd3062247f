"""D3QL trains bit for bit as pinned: the weights and the learning curve of fixed-seed runs.

Speed work on the learner (`FlatLearner`, `_gradient_steps` run as TorchScript or by Python, the loop's
greedy forward) must not change what it learns, so that the shipped pretrained artifacts stay what the
code makes. Each case trains `tiny` from a fixed seed and hashes the online network's weights
and every checkpoint of the learning curve (steps, reward rate, greedy table); the digests were
produced by the code before the TorchScript learner (main at 20093b2). A changed operation,
order of operations or constant changes a float somewhere and so the digest (a perturbed Adam
ε, 1e-8 → 1.0001e-8, fails every case).

The digests hold for this CPU build (torch 2.13 CPU, MKL, AVX-512), as the bit-for-bit pretrained
test does: another BLAS or vector width rounds the matrix products differently.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from policies.learn import d3ql
from policies.world.model import FLIGHT, PAPER, World
from policies.world.scenario import load


def training_digest(objective: d3ql.Objective, world: World, steps: int = 4_000, seed: int = 0) -> str:
    """sha256 of the trained weights (by name) and of every checkpoint of the learning curve."""
    config = d3ql.D3QLConfig(objective=objective)
    result = d3ql.train(load("tiny"), steps, seed, config, report_every=500, on_progress=lambda _: None,
                        world=world)
    digest = hashlib.sha256()
    for name in sorted(result.weights):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(result.weights[name]).tobytes())
    for checkpoint in result.checkpoints:
        digest.update(np.array([checkpoint.steps, checkpoint.reward_rate], dtype=np.float64).tobytes())
        digest.update(np.ascontiguousarray(checkpoint.actions, dtype=np.int64).tobytes())
    digest.update(np.array([result.reward_rate], dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(result.actions, dtype=np.int64).tobytes())
    return digest.hexdigest()


PINNED = {
    ("discounted", FLIGHT): "10551e1470b4b7b6a4bb42b2466be33904d262efad08cc4a1e69a62307c46ee3",
    ("average", FLIGHT): "00d449551eb2076bfe937371df73e2a674c8b4325088481ec67b5e41213447fe",
    ("average", PAPER): "ab733a314b7c108c91616da75924c61e8d82faa463013d6a280ff42971b31322",
}


@pytest.mark.parametrize(("objective", "world"), list(PINNED), ids=lambda v: str(v))
def test_training_is_bit_for_bit_the_pinned_one(objective, world):
    assert training_digest(objective, world) == PINNED[(objective, world)]


@pytest.mark.parametrize(("objective", "world"), [("average", FLIGHT)], ids=lambda v: str(v))
def test_the_gradient_steps_run_by_python_train_the_same(objective, world, monkeypatch):
    """The fallback where TorchScript cannot compile: `_gradient_steps` and `_greedy_levels` run by
    Python, the same digest."""
    monkeypatch.setattr(d3ql, "scripted", lambda function: function)
    assert training_digest(objective, world) == PINNED[(objective, world)]
