"""`policies train d3ql`: the artifact it writes, and the errors it gives."""

from __future__ import annotations

import json

import numpy as np

from policies.artifacts.artifact import read_artifact
from policies.cli import main
from policies.learn import d3ql


def test_train_writes_an_artifact_with_weights_and_every_hyperparameter(tmp_path, capsys, tiny):
    out = tmp_path / "art"
    code = main(["train", "d3ql", "--scenario", "tiny", "--steps", "2000", "--seed", "3", "--out", str(out),
                 "--objective", "average", "--hidden", "32", "--no-progress", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    artifact = read_artifact(out, tiny)
    assert (artifact.algorithm, artifact.objective, artifact.manifest["seed"]) == ("d3ql", "average", 3)
    assert artifact.manifest["steps"] == summary["steps"] >= 2000
    hyper = artifact.manifest["hyperparameters"]
    assert set(d3ql.D3QLConfig().to_dict()) <= set(hyper)
    assert (hyper["hidden"], hyper["gamma"]) == (32, d3ql.D3QLConfig().average_gamma)
    assert summary["gain"] == artifact.manifest["figures"]["gain"]
    network = d3ql.network_from_weights(artifact.weights, tiny.A)
    assert np.array_equal(d3ql.greedy_actions(network, tiny), artifact.actions)


def test_bad_steps_is_one_clear_error(tmp_path, capsys):
    argv = ["train", "d3ql", "--scenario", "tiny", "--steps", "0", "--seed", "0", "--out", str(tmp_path)]
    code = main(argv)
    assert code == 2
    assert "argument --steps: expected an integer in 1..10000000000, got 0" in capsys.readouterr().err
