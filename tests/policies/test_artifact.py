"""Policy artifacts: round trip, and every refusal says what is wrong."""

from __future__ import annotations

import json

import numpy as np
import pytest

from policies.artifacts.artifact import FORMAT, ArtifactError, read_artifact, sha256_of, write_artifact
from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import exact_figures
from policies.world.model import PAPER


def write(path, scenario, **kw):
    args = {
        "algorithm": "fixed-speed",
        "objective": "average",
        "hyperparameters": {"level": 1},
        "steps": None,
        "seed": None,
    }
    args.update(kw)
    return write_artifact(path, scenario, fixed_speed(scenario, 1), **args, world=PAPER)


def test_round_trip_with_weights(tmp_path, tiny):
    weights = {"head.weight": np.arange(6, dtype=np.float32).reshape(2, 3), "head.bias": np.zeros(2)}
    out = write(tmp_path / "art", tiny, algorithm="d3ql", weights=weights, steps=100, seed=7)
    art = read_artifact(out, tiny)
    assert np.array_equal(art.actions, fixed_speed(tiny, 1))
    assert art.actions.dtype == np.int64
    assert set(art.weights) == set(weights)
    assert np.array_equal(art.weights["head.weight"], weights["head.weight"])
    m = art.manifest
    assert m["format"] == FORMAT and m["format_version"] == 1
    assert m["scenario"] == tiny.to_dict()
    assert m["scenario_fingerprint"] == tiny.fingerprint()
    assert (m["algorithm"], m["objective"], m["steps"], m["seed"]) == ("d3ql", "average", 100, 7)
    assert m["hyperparameters"] == {"level": 1}
    assert m["figures"] == exact_figures(tiny, fixed_speed(tiny, 1), PAPER).to_dict()
    assert art.scenario == tiny


def test_reading_without_a_scenario_rebuilds_the_recorded_one(tmp_path, paper):
    art = read_artifact(write(tmp_path / "a", paper))
    assert art.scenario == paper


def test_refuses_another_scenario_saying_which_keys_differ(tmp_path, paper):
    out = write(tmp_path / "a", paper)
    with pytest.raises(ArtifactError, match=r"charging\.mean_slots: artifact 10\.0, scenario 15\.0"):
        read_artifact(out, paper.with_charging_time(15.0))


def test_refuses_a_changed_policy_file(tmp_path, tiny):
    out = write(tmp_path / "a", tiny)
    np.savez(out / "policy.npz", actions=fixed_speed(tiny, 0))
    with pytest.raises(ArtifactError, match=r"checksum mismatch for policy\.npz"):
        read_artifact(out, tiny)


def edit_manifest(out, **changes):
    m = json.loads((out / "manifest.json").read_text())
    m.update(changes)
    (out / "manifest.json").write_text(json.dumps(m))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"format": "something/else"}, r"unknown format 'something/else'"),
        ({"format_version": 2}, r"unsupported format_version 2"),
        ({"scenario_fingerprint": "0" * 64}, r"scenario_fingerprint does not match"),
    ],
)
def test_refuses_bad_manifests(tmp_path, tiny, changes, message):
    out = write(tmp_path / "a", tiny)
    edit_manifest(out, **changes)
    with pytest.raises(ArtifactError, match=message):
        read_artifact(out)


def test_refuses_a_manifest_without_a_key(tmp_path, tiny):
    out = write(tmp_path / "a", tiny)
    m = json.loads((out / "manifest.json").read_text())
    del m["seed"]
    (out / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ArtifactError, match="missing key 'seed'"):
        read_artifact(out)


def test_refuses_what_is_not_an_artifact(tmp_path):
    with pytest.raises(ArtifactError, match="not a policy artifact"):
        read_artifact(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ArtifactError, match=r"manifest\.json is missing"):
        read_artifact(tmp_path / "empty")
    (tmp_path / "empty" / "manifest.json").write_text("{not json")
    with pytest.raises(ArtifactError, match="cannot read the manifest"):
        read_artifact(tmp_path / "empty")


def test_never_unpickles(tmp_path, tiny):
    out = write(tmp_path / "a", tiny)
    # An object array can only be stored as a pickle; with a matching checksum it still must not load.
    evil = {"weights.x": np.array([{"a": 1}], dtype=object)}
    np.savez(out / "policy.npz", actions=fixed_speed(tiny, 1), **evil)
    edit_manifest(out, files={"policy.npz": sha256_of(out / "policy.npz")})
    with pytest.raises(ArtifactError, match="cannot read the arrays"):
        read_artifact(out, tiny)


def test_refuses_to_write_a_bad_policy(tmp_path, tiny):
    with pytest.raises(ArtifactError, match=r"shape"):
        write_artifact(
            tmp_path / "a",
            tiny,
            np.zeros((2, 2), dtype=np.int64),
            algorithm="x",
            objective="average",
            hyperparameters={},
            steps=None,
            seed=None, world=PAPER)
    with pytest.raises(ArtifactError, match="objective 'fast'"):
        write(tmp_path / "b", tiny, objective="fast")


def test_pretrained_paths_and_every_shipped_artifact_reads_against_its_scenario():
    from policies import pretrained
    from policies.world.scenario import load

    assert pretrained.path("paper").name == "paper-d3ql-average"
    assert pretrained.path("paper", world="paper").name == "paper-d3ql-average-paper-world"
    assert pretrained.path("tiny", "qlearning", "discounted").name == "tiny-qlearning-discounted"
    for name in pretrained.available():
        art = read_artifact(pretrained.PRETRAINED_DIR / name)
        assert art.scenario is not None
        scenario = load(art.scenario.name)
        assert name == pretrained.path(scenario.name, art.algorithm, art.objective, art.world).name
        read_artifact(pretrained.PRETRAINED_DIR / name, scenario)


def test_writing_and_reading_build_the_model_once(tmp_path, tiny, monkeypatch):
    """`model_of` keeps one Model per scenario: the check, the figures and the reader share it."""
    from policies.exact.evaluation import model_of
    from policies.world.model import Model

    built = []
    original = Model.__init__

    def counting(self, scenario, world="flight"):
        built.append(scenario)
        original(self, scenario, world)

    model_of.cache_clear()
    monkeypatch.setattr(Model, "__init__", counting)
    out = write(tmp_path / "art", tiny)
    read_artifact(out, tiny)
    assert len(built) == 1
    model_of.cache_clear()  # no Model built under the patch stays cached for other tests
