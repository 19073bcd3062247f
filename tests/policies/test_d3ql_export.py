"""Exports of a trained D3QL policy round-trip to the same actions; loaders refuse what differs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from policies.artifacts.artifact import read_artifact, write_artifact
from policies.artifacts.table_policy import TableError, TablePolicy
from policies.cli import main
from policies.exact.baselines import fixed_speed
from policies.learn import d3ql
from policies.world.model import PAPER


@pytest.fixture(scope="module")
def artifact(tmp_path_factory, tiny):
    result = d3ql.train(tiny, 2_000, seed=0, config=d3ql.D3QLConfig(learning_starts=200), world=PAPER)
    out = tmp_path_factory.mktemp("d3ql") / "tiny-d3ql"
    return write_artifact(out, tiny, result.actions, algorithm="d3ql", objective="discounted",
                          hyperparameters=result.config.to_dict(), steps=result.steps, seed=0,
                          weights=dict(result.weights), world=PAPER)


def raw_decision_states(scenario):
    g, e = np.meshgrid(np.arange(scenario.G), np.arange(1, scenario.E + 1), indexing="ij")
    rows = np.stack([g.ravel() // scenario.L, g.ravel() % scenario.L, e.ravel()], axis=1)
    return rows.astype(np.float32)


def export(artifact, fmt, out, *extra):
    return main(["export", str(artifact), "--format", fmt, "--out", str(out), *extra])


def test_table_round_trip_with_numpy_alone(artifact, tmp_path, tiny):
    out = tmp_path / "policy.json"
    assert export(artifact, "table", out) == 0
    policy = TablePolicy.load(out, tiny)
    actions = read_artifact(artifact, tiny).actions
    assert np.array_equal(policy.actions, actions)
    assert all(policy.speed_level(g, e) == actions[g, e] for g in range(tiny.G) for e in range(1, tiny.E + 1))
    assert policy.speed_level_in_cell(1, 2, 5) == actions[1 * tiny.L + 2, 5]
    assert (policy.algorithm, policy.objective) == ("d3ql", "discounted")


@pytest.mark.parametrize(
    "code",
    [
        "import sys, policies.artifacts.table_policy; sys.exit('torch' in sys.modules)",
        # The command line offers every D3QL flag without loading torch (a table export never does).
        "import sys, policies.cli; policies.cli.build_parser(); sys.exit('torch' in sys.modules)",
    ],
)
def test_no_torch_where_none_is_needed(code):
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_torchscript_round_trip(artifact, tmp_path, tiny):
    out = tmp_path / "policy.pt"
    assert export(artifact, "torchscript", out) == 0
    module = torch.jit.load(str(out))
    with torch.no_grad():
        q = module(torch.from_numpy(raw_decision_states(tiny))).numpy()
    actions = read_artifact(artifact).actions
    assert np.array_equal(q.argmax(axis=1).reshape(tiny.G, tiny.E), actions[:, 1:])


def test_onnx_round_trip(artifact, tmp_path, tiny):
    import onnxruntime as ort  # the dev extra installs it: this test runs on every landing, never skips

    out = tmp_path / "policy.onnx"
    assert export(artifact, "onnx", out) == 0
    session = ort.InferenceSession(str(out))
    (q,) = session.run(["q_values"], {"state": raw_decision_states(tiny)})
    actions = read_artifact(artifact).actions
    assert np.array_equal(q.argmax(axis=1).reshape(tiny.G, tiny.E), actions[:, 1:])
    network = d3ql.network_from_weights(read_artifact(artifact).weights, tiny.A)
    with torch.no_grad():
        expected = network(torch.from_numpy(d3ql.decision_state_inputs(tiny))).numpy()
    assert np.allclose(q, expected, atol=1e-5)


def test_table_for_another_world_is_refused_naming_the_key(artifact, tmp_path, tiny):
    out = tmp_path / "policy.json"
    export(artifact, "table", out)
    with pytest.raises(TableError, match=r"charging\.mean_slots: table 3\.0, scenario 5\.0"):
        TablePolicy.load(out, tiny.with_charging_time(5.0))


def test_tampered_table_is_refused(artifact, tmp_path, tiny):
    out = tmp_path / "policy.json"
    export(artifact, "table", out)
    doc = json.loads(out.read_text())
    doc["actions"][3][4] = 1 - doc["actions"][3][4]
    out.write_text(json.dumps(doc))
    with pytest.raises(TableError, match="checksum mismatch for actions"):
        TablePolicy.load(out, tiny)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("format", "something-else", "unknown format 'something-else'"),
        ("format_version", 2, "unsupported format_version 2"),
        ("scenario_fingerprint", "0" * 64, "scenario_fingerprint does not match"),
    ],
)
def test_table_header_refusals(artifact, tmp_path, tiny, key, value, message):
    out = tmp_path / "policy.json"
    export(artifact, "table", out)
    doc = json.loads(out.read_text())
    doc[key] = value
    out.write_text(json.dumps(doc))
    with pytest.raises(TableError, match=message):
        TablePolicy.load(out)


def test_decide_refuses_states_without_a_decision(artifact, tmp_path, tiny):
    out = tmp_path / "policy.json"
    export(artifact, "table", out)
    policy = TablePolicy.load(out)
    with pytest.raises(ValueError, match="e = 0 takes no decision"):
        policy.speed_level(0, 0)
    with pytest.raises(ValueError, match=f"g = {tiny.G} is outside"):
        policy.speed_level(tiny.G, 1)


def test_export_refuses_an_artifact_for_another_world(artifact, tmp_path, capsys, tiny):
    other = tmp_path / "other.toml"
    text = Path(tiny.source).read_text()
    other.write_text(text.replace("mean_slots = 3.0", "mean_slots = 7.0"))
    assert export(artifact, "torchscript", tmp_path / "x.pt", "--scenario", str(other)) == 2
    assert "charging.mean_slots: artifact 3.0, scenario 7.0" in capsys.readouterr().err


def test_network_export_of_a_table_artifact_is_refused(tmp_path, capsys, tiny):
    art = write_artifact(tmp_path / "fixed", tiny, fixed_speed(tiny, 0), algorithm="fixed-speed",
                         objective="average", hyperparameters={"level": 0}, steps=None, seed=None,
                         world=PAPER)
    assert export(art, "torchscript", tmp_path / "x.pt") == 2
    assert "has no network weights to export; use --format table" in capsys.readouterr().err
