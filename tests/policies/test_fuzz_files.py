"""Fuzzing what `policies` reads from outside: scenario files, artifacts, policy tables, option values.

Whatever Hypothesis makes, reading ends in the value or in the reader's own one-line error
(ScenarioError, ArtifactError, TableError, argparse's exit 2): never another exception, never a
hang (pytest-timeout), never a world past the limits. Profiles: tests/conftest.py.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from policies.artifacts.artifact import ArtifactError, read_artifact, write_artifact
from policies.artifacts.table import table_document
from policies.artifacts.table_policy import TableError, TablePolicy
from policies.cli import main
from policies.exact.solver import solve_average
from policies.io.bounded_read import InputFileError, parse_json
from policies.world import limits
from policies.world.model import Model
from policies.world.scenario import SHIPPED_DIR, Scenario, ScenarioError, from_dict, load

TINY = load("tiny")
TINY_DICT = TINY.to_dict()

# Values a hostile file puts where a number belongs.
hostile_scalars = st.one_of(
    st.integers(min_value=-(2**80), max_value=2**80),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1, 2**63, 2**64, 1e300, 1e-300, -0.0, True, False, "", "1", None]),
    st.text(max_size=20),
)
hostile_values = st.recursive(hostile_scalars, lambda inner: st.lists(inner, max_size=5)
                              | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=12)


def _keys(document: dict[str, Any], prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    for key, value in document.items():
        out.append((*prefix, key))
        if isinstance(value, dict):
            out += _keys(value, (*prefix, key))
    return out


SCENARIO_KEYS = _keys(TINY_DICT)


def _assert_within_limits(scenario: Scenario) -> None:
    assert scenario.G * (scenario.E + 2) <= limits.MAX_STATES
    assert sum(scenario.iot.nodes_per_cell) <= limits.MAX_NODES
    for number in (scenario.reward.omega, scenario.reward.w1, scenario.reward.w2, scenario.z, *scenario.iot.p,
                   *scenario.flight.station_ned, scenario.flight.altitude_m):
        assert math.isfinite(number)


@given(path=st.sampled_from(SCENARIO_KEYS), value=hostile_values)
def test_any_value_anywhere_in_a_scenario(path: tuple[str, ...], value: Any) -> None:
    document = copy.deepcopy(TINY_DICT)
    target = document
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    try:
        scenario = from_dict(document, source="fuzz")
    except ScenarioError as error:
        assert str(error).startswith("fuzz: ")
        return
    _assert_within_limits(scenario)


@given(data=st.binary(max_size=400) | st.text(max_size=400).map(str.encode))
def test_any_bytes_as_a_scenario_file(tmp_path_factory: pytest.TempPathFactory, data: bytes) -> None:
    path = tmp_path_factory.mktemp("scenario") / "fuzz.toml"
    path.write_bytes(data)
    try:
        _assert_within_limits(load(path))
    except ScenarioError as error:
        assert str(path) in str(error)


@given(cut=st.integers(min_value=0, max_value=2000), noise=st.binary(max_size=40))
def test_damaged_toml_text(tmp_path_factory: pytest.TempPathFactory, cut: int, noise: bytes) -> None:
    text = (SHIPPED_DIR / "paper.toml").read_bytes()
    path = tmp_path_factory.mktemp("scenario") / "damaged.toml"
    path.write_bytes(text[:cut] + noise + text[cut:])
    with contextlib.suppress(ScenarioError):
        _assert_within_limits(load(path))


@pytest.fixture(scope="module")
def artifact_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("artifact") / "art"
    write_artifact(out, TINY, solve_average(Model(TINY)).policy, algorithm="exact-average",
                   objective="average", hyperparameters={}, steps=None, seed=None)
    return out


def _copy_with(artifact: Path, target: Path, *, manifest: dict[str, Any] | None = None,
               policy: bytes | None = None) -> Path:
    target.mkdir()
    policy_bytes = (artifact / "policy.npz").read_bytes() if policy is None else policy
    (target / "policy.npz").write_bytes(policy_bytes)
    document = json.loads((artifact / "manifest.json").read_text()) if manifest is None else manifest
    if isinstance(document.get("files"), dict) and "policy.npz" in document["files"]:
        # Resealed, as a forger would.
        document["files"]["policy.npz"] = hashlib.sha256(policy_bytes).hexdigest()
    (target / "manifest.json").write_text(json.dumps(document))
    return target


@given(data=st.data())
def test_damaged_policy_archives(artifact_dir: Path, tmp_path_factory: pytest.TempPathFactory,
                                 data: st.DataObject) -> None:
    original = (artifact_dir / "policy.npz").read_bytes()
    edits = data.draw(st.lists(st.tuples(st.integers(0, len(original) - 1), st.integers(0, 255)), max_size=8))
    damaged = bytearray(original)
    for at, byte in edits:
        damaged[at] = byte
    cut = data.draw(st.integers(0, len(damaged)))
    target = _copy_with(artifact_dir, tmp_path_factory.mktemp("a") / "art", policy=bytes(damaged[:cut]))
    try:
        read = read_artifact(target)
    except ArtifactError:
        return
    assert read.actions.shape == (TINY.G, TINY.E + 1)


@given(arrays=st.dictionaries(st.sampled_from(["actions", "weights.w", "extra", "weights.b"]),
                              st.sampled_from(["int", "float", "nan", "bool", "big", "3d", "empty", "uint"]),
                              min_size=1, max_size=3))
def test_archives_of_any_arrays(artifact_dir: Path, tmp_path_factory: pytest.TempPathFactory,
                                arrays: dict[str, str]) -> None:
    shape = (TINY.G, TINY.E + 1)
    made = {"int": np.zeros(shape, dtype=np.int64), "float": np.full(shape, 0.5),
            "nan": np.full(shape, np.nan), "bool": np.zeros(shape, dtype=bool),
            "big": np.full(shape, 2**62, dtype=np.int64), "3d": np.zeros((2, 2, 2), dtype=np.int64),
            "empty": np.zeros((0,), dtype=np.int64), "uint": np.full(shape, 2**63, dtype=np.uint64)}
    buffer = io.BytesIO()
    np.savez(buffer, **{name: made[kind] for name, kind in arrays.items()})
    target = _copy_with(artifact_dir, tmp_path_factory.mktemp("a") / "art", policy=buffer.getvalue())
    try:
        read = read_artifact(target)
    except ArtifactError:
        return
    assert read.actions.min() >= 0 and read.actions[:, 1:].max() < TINY.A
    assert all(np.isfinite(w).all() for w in read.weights.values())


@given(path=st.sampled_from([("format",), ("format_version",), ("scenario",), ("scenario_fingerprint",),
                             ("algorithm",), ("objective",), ("files",), ("files", "policy.npz"),
                             ("scenario", "uav"), ("scenario", "uav", "battery_units"), ("figures",)]),
       value=hostile_values)
def test_any_value_in_a_manifest(artifact_dir: Path, tmp_path_factory: pytest.TempPathFactory,
                                 path: tuple[str, ...], value: Any) -> None:
    manifest = json.loads((artifact_dir / "manifest.json").read_text())
    target = manifest
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    where = tmp_path_factory.mktemp("a") / "art"
    where.mkdir()
    (where / "policy.npz").write_bytes((artifact_dir / "policy.npz").read_bytes())
    (where / "manifest.json").write_text(json.dumps(manifest))
    with contextlib.suppress(ArtifactError):
        read_artifact(where)


@given(row=st.integers(0, TINY.G - 1), column=st.integers(0, TINY.E), value=hostile_values)
def test_any_entry_in_a_policy_table(artifact_dir: Path, row: int, column: int, value: Any) -> None:
    from policies.artifacts.table import actions_checksum

    document = table_document(read_artifact(artifact_dir))
    document["actions"][row][column] = value
    try:
        document["actions_sha256"] = actions_checksum(document["actions"])
    except (TypeError, ValueError):
        return  # not even JSON: no file could hold it
    try:
        policy = TablePolicy.from_document(json.loads(json.dumps(document)), "fuzz")
    except TableError:
        return
    assert policy.actions.dtype == np.int64 and policy.actions[:, 1:].max() < TINY.A


@given(text=st.text(max_size=300) | st.sampled_from(["[" * 200, '{"a":' * 100, "NaN", "-Infinity", "1e999"]))
def test_strict_json(text: str) -> None:
    try:
        value = parse_json(text, "fuzz")
    except InputFileError as error:
        assert str(error).startswith("fuzz: ")
        return
    json.dumps(value, allow_nan=True)  # whatever came out is plain data


OPTION_CASES = [
    ["evaluate", "--fixed", "{v}", "--scenario", "tiny"],
    ["evaluate", "--fixed", "0", "--scenario", "tiny", "--charging-time", "{v}"],
    ["evaluate", "--fixed", "0", "--scenario", "tiny", "--monte-carlo", "--runs", "2", "--slots", "50",
     "--seed", "{v}"],
    ["solve", "tiny", "--objective", "discounted", "--gamma", "{v}"],
    ["train", "qlearning", "--scenario", "tiny", "--steps", "{v}", "--seed", "0", "--out", "{out}"],
    ["train", "qlearning", "--scenario", "tiny", "--steps", "20", "--seed", "0", "--out", "{out}",
     "--lr", "{v}"],
    ["train", "qlearning", "--scenario", "tiny", "--steps", "20", "--seed", "0", "--out", "{out}",
     "--epsilon-decay", "{v}"],
]


@given(case=st.sampled_from(OPTION_CASES),
       value=st.one_of(st.sampled_from(["nan", "inf", "-inf", "1e999", "-1", "0", "1", "0.5", "2", "", "x",
                                        str(2**64), "1e-300", "-0"]),
                       st.integers(-(2**70), 2**70).map(str), st.floats().map(repr)))
def test_any_option_value(tmp_path_factory: pytest.TempPathFactory, capsys: pytest.CaptureFixture[str],
                          case: list[str], value: str) -> None:
    out = tmp_path_factory.mktemp("out") / "art"
    argv = [a.replace("{v}", value).replace("{out}", str(out)) for a in case]
    if "--steps" in argv and argv[argv.index("--steps") + 1] == value:
        try:
            if int(value) > 200:
                return  # a long training run is not what this test is about
        except ValueError:
            pass
    try:
        code = main(argv)
    except SystemExit as exit_:  # only --help exits this way
        code = exit_.code  # type: ignore[assignment]
    captured = capsys.readouterr()
    assert code in (0, 2), captured
    assert "Traceback" not in captured.err
    if code == 2:
        assert len([line for line in captured.err.splitlines() if "error:" in line]) == 1, captured.err
    if (out / "manifest.json").exists():
        manifest = (out / "manifest.json").read_text()
        assert "NaN" not in manifest and "Infinity" not in manifest
