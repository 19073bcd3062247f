"""D3QL trains bit for bit as pinned: the weights and the learning curve of fixed-seed runs.

Speed work on the learner (`FlatLearner`, `_gradient_steps` run as TorchScript or by Python, the loop's
greedy forward) must not change what it learns, so that the shipped pretrained artifacts stay what the
code makes. Each case trains `tiny` from a fixed seed and hashes the online network's weights
and every checkpoint of the learning curve (steps, reward rate, greedy table); the digests were
produced by the code before the TorchScript learner (main at 20093b2). A changed operation,
order of operations or constant changes a float somewhere and so the digest (a perturbed Adam
ε, 1e-8 → 1.0001e-8, fails every case).

The digests hold for one CPU build and vector width (torch 2.13 CPU, MKL): another BLAS or vector
width rounds the matrix products differently. They are pinned for the two widths this project's
machines have, AVX-512 and AVX2 (`torch.backends.cpu.get_cpu_capability()`), each made by the code
before the TorchScript learner on such a machine (20093b2 gives the AVX2 digests on an AMD EPYC,
as main does); on another width the cases skip and say why.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch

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


CASES = [("discounted", FLIGHT), ("average", FLIGHT), ("average", PAPER)]
PINNED = {
    "AVX512": {
        ("discounted", FLIGHT): "10551e1470b4b7b6a4bb42b2466be33904d262efad08cc4a1e69a62307c46ee3",
        ("average", FLIGHT): "00d449551eb2076bfe937371df73e2a674c8b4325088481ec67b5e41213447fe",
        ("average", PAPER): "ab733a314b7c108c91616da75924c61e8d82faa463013d6a280ff42971b31322",
    },
    "AVX2": {
        ("discounted", FLIGHT): "bc4b658f019bf99544c812aac18aa7777093b2d0702699901f79c2a91c9d321c",
        ("average", FLIGHT): "8f44813139ef2522aff3a6d152420d2e3f6b8da260fc85a2e78d749660d90651",
        ("average", PAPER): "b37030e18e02e7de096916785c3870654413faa47ce83f89216d25648a55c800",
    },
}


def pinned(objective: d3ql.Objective, world: World) -> str:
    """The pinned digest for this machine's vector width; skips where none was pinned."""
    capability = torch.backends.cpu.get_cpu_capability()
    if capability not in PINNED:
        pytest.skip(f"no digest pinned for CPU capability {capability} (pinned: {', '.join(PINNED)})")
    return PINNED[capability][(objective, world)]


@pytest.mark.parametrize(("objective", "world"), CASES, ids=lambda v: str(v))
def test_training_is_bit_for_bit_the_pinned_one(objective, world):
    assert training_digest(objective, world) == pinned(objective, world)


@pytest.mark.parametrize(("objective", "world"), [("average", FLIGHT)], ids=lambda v: str(v))
def test_the_gradient_steps_run_by_python_train_the_same(objective, world, monkeypatch):
    """The fallback where TorchScript cannot compile: `_gradient_steps` and `_greedy_levels` run by
    Python, the same digest."""
    monkeypatch.setattr(d3ql, "scripted", lambda function: function)
    assert training_digest(objective, world) == pinned(objective, world)
