"""The bad-input campaign of issue 12 against `policies`: every case ends in one error line and exit 2.

Each case is a file or an option a careless user or an attacker could hand over; none may end in a
traceback, a hang, a silently accepted value, or a NaN in a JSON document.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from policies.artifacts.artifact import MAX_POLICY_BYTES, read_artifact
from policies.cli import main
from policies.world.scenario import SHIPPED_DIR

TINY = (SHIPPED_DIR / "tiny.toml").read_text()


def error_of(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    """Run `policies argv`; assert exit 2, no traceback and exactly one error line; return that line."""
    code = main(list(argv))
    captured = capsys.readouterr()
    assert code == 2, captured
    assert "Traceback" not in captured.err
    errors = [line for line in captured.err.splitlines() if "error:" in line]
    assert len(errors) == 1, captured.err
    return errors[0]


def scenario_file(tmp_path: Path, text: str | bytes, name: str = "bad.toml") -> str:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return str(path)


@pytest.mark.parametrize(("old", "new", "message"), [
    ("cells = 2", "cells = 9223372036854775808", "route.cells: 9223372036854775808 is beyond the limit"),
    ("cells = 2", "cells = 1180591620717411303424", "is beyond the limit of 10000 cells"),
    ("cell_length_m = 20.0", "cell_length_m = 1e300", "route.cell_length_m: 1e+300 is beyond the limit"),
    ("location_step_m = 5.0", "location_step_m = 1e-300", "beyond the limit of 2,000,000 states"),
    ("battery_units = 12", "battery_units = 1000000000000", "uav.battery_units: 8 locations × 1000000000000"),
    ("nodes_per_cell = 8", "nodes_per_cell = 100000000000", "iot.nodes_per_cell[0]: 100000000000 is beyond"),
    ("omega = 5.0", "omega = nan", "reward.omega: expected a finite number, got nan"),
    ("w2 = 0.5", "w2 = inf", "reward.w2: expected a finite number, got inf"),
    ("station_ned = [5.0, 5.0]", "station_ned = [inf, 5.0]",
     "flight.station_ned[0]: expected a finite number"),
    ("mean_slots = 3.0", "mean_slots = 1e300", "charging.mean_slots: 1e+300 is beyond the limit"),
    ("gamma = 0.9", "gamma = nan", "learning.gamma: expected a discount in [0, 1), got nan"),
    ("altitude_m = 10.0", "altitude_m = 1e300", "flight.altitude_m: 1e+300 is beyond the limit"),
    ('name = "tiny"', 'name = "a\\u0000b"', "name: expected 1 to 100 printable characters"),
])
def test_scenario_values_past_the_limits(tmp_path: Path, capsys: pytest.CaptureFixture[str], old: str,
                                         new: str, message: str) -> None:
    assert old in TINY
    path = scenario_file(tmp_path, TINY.replace(old, new))
    assert message in error_of(capsys, "solve", path, "--objective", "average")


def test_scenario_files_that_are_not_toml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cases = {
        "not UTF-8 text": scenario_file(tmp_path, b'name = "\xff\xfe"\n', "latin.toml"),
        "nested too deeply": scenario_file(tmp_path, "a = " + "[" * 5000 + "]" * 5000 + "\n", "deep.toml"),
        "malformed TOML": scenario_file(tmp_path, "", "empty.toml"),
        "not a regular file": "/dev/zero",
        "larger than the limit": scenario_file(tmp_path, "#" * (2 << 20), "huge.toml"),
        "a directory": str(tmp_path),
    }
    for message, path in cases.items():
        line = error_of(capsys, "solve", path, "--objective", "average")
        assert message in line or (message == "malformed TOML" and "missing required key" in line), line


@pytest.fixture
def artifact(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Path:
    out = tmp_path / "art"
    assert main(["solve", "tiny", "--objective", "average", "--out", str(out)]) == 0
    capsys.readouterr()
    return out


def _reseal(artifact: Path) -> None:
    """Record the policy file's new checksum: an attacker who writes the file can write the manifest."""
    manifest = json.loads((artifact / "manifest.json").read_text())
    manifest["files"]["policy.npz"] = hashlib.sha256((artifact / "policy.npz").read_bytes()).hexdigest()
    (artifact / "manifest.json").write_text(json.dumps(manifest))


def _zip_bomb(path: Path, unpacked: int) -> None:
    """A valid zip whose one member inflates to `unpacked` bytes of zeros (a few hundred kB on disk)."""
    chunk = bytes(1 << 20)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive, \
            archive.open("actions.npy", "w", force_zip64=True) as member:
        for _ in range(unpacked // len(chunk) + 1):
            member.write(chunk)


@pytest.mark.parametrize("damage", ["truncated", "empty", "zip_bomb", "not_zip", "object_array",
                                    "float_actions", "nan_weights"])
def test_damaged_policy_archives(artifact: Path, capsys: pytest.CaptureFixture[str], damage: str) -> None:
    policy = artifact / "policy.npz"
    if damage == "truncated":
        policy.write_bytes(policy.read_bytes()[:300])
    elif damage == "empty":
        policy.write_bytes(b"")
    elif damage == "zip_bomb":
        _zip_bomb(policy, MAX_POLICY_BYTES + 1)
    elif damage == "not_zip":
        policy.write_bytes(b"\x93NUMPY" + bytes(100))
    else:
        actions = read_artifact(artifact).actions
        arrays = {"actions": actions}
        if damage == "object_array":
            arrays = {"actions": np.array([[1, "x"]], dtype=object)}
        elif damage == "float_actions":
            arrays = {"actions": actions + 0.7}
        else:
            arrays["weights.layer"] = np.array([1.0, np.nan])
        np.savez(policy, allow_pickle=True, **arrays)
    _reseal(artifact)
    line = error_of(capsys, "evaluate", str(artifact), "--json")
    assert str(policy) in line


@pytest.mark.parametrize(("manifest", "message"), [
    ("/dev/zero", "not a regular file"),
    ("[" * 100_000, "nested deeper than 64 levels"),
    (b"\xff\xfe{}", "not UTF-8"),
    ('{"format": NaN}', "NaN is not a JSON number"),
    ("", "not valid JSON"),
])
def test_manifests_that_cannot_be_read(artifact: Path, capsys: pytest.CaptureFixture[str],
                                       manifest: str | bytes, message: str) -> None:
    target = artifact / "manifest.json"
    target.unlink()
    if manifest == "/dev/zero":
        target.symlink_to("/dev/zero")
    elif isinstance(manifest, bytes):
        target.write_bytes(manifest)
    else:
        target.write_text(manifest)
    assert message in error_of(capsys, "evaluate", str(artifact))


def test_a_recorded_scenario_with_nan_is_refused(artifact: Path, capsys: pytest.CaptureFixture[str]) -> None:
    manifest = json.loads((artifact / "manifest.json").read_text())
    manifest["scenario"]["reward"]["omega"] = 1e999  # what json reads as infinity
    (artifact / "manifest.json").write_text(json.dumps(manifest).replace("Infinity", "1e999"))
    assert "reward.omega: expected a finite number" in error_of(capsys, "evaluate", str(artifact))


@pytest.mark.parametrize(("learner", "flag", "value", "message"), [
    ("qlearning", "--lr", "nan", "--lr nan: expected a finite number in (0, 1]"),
    ("qlearning", "--gamma", "1", "--gamma 1.0: expected a finite number in [0, 1)"),
    ("qlearning", "--epsilon-start", "5", "--epsilon-start 5.0: expected a finite number in [0, 1]"),
    ("qlearning", "--lr-power", "0.2", "--lr-power 0.2"),
    ("qlearning", "--envs", "0", "--envs 0"),
    ("d3ql", "--learning-rate", "nan", "--learning-rate nan"),
    ("d3ql", "--average-gamma", "1", "--average-gamma 1.0"),
    ("d3ql", "--epsilon-end", "-1", "--epsilon-end -1.0"),
    ("d3ql", "--grad-clip", "inf", "--grad-clip inf"),
    ("d3ql", "--hidden", "0", "--hidden 0"),
])
def test_hyperparameters_out_of_range(tmp_path: Path, capsys: pytest.CaptureFixture[str], learner: str,
                                      flag: str, value: str, message: str) -> None:
    out = tmp_path / "art"
    line = error_of(capsys, "train", learner, "--scenario", "tiny", "--steps", "10", "--seed", "0",
                    "--out", str(out), flag, value)
    assert message in line
    assert not (out / "manifest.json").exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["train", "qlearning", "--scenario", "tiny", "--steps", "10", "--seed", str(2**70), "--out", "{tmp}/a"],
     "argument --seed: expected an integer in 0..4294967295"),
    (["train", "qlearning", "--scenario", "tiny", "--steps", "-1", "--seed", "0", "--out", "{tmp}/a"],
     "argument --steps"),
    (["train", "qlearning", "--scenario", "tiny", "--steps", "10", "--seed", "0", "--out", "/proc/x/art"],
     "--out /proc/x/art: cannot write in /proc/x/art"),
    (["train", "qlearning", "--scenario", "tiny", "--steps", "10", "--seed", "0", "--out", "{tmp}/file/a"],
     "(Not a directory)"),
    (["solve", "tiny", "--objective", "average", "--out", "/proc/version"], "exists and is not a directory"),
    (["evaluate", "--fixed", "0", "--scenario", "tiny", "--charging-time", "nan"],
     "argument --charging-time"),
    (["evaluate", "--fixed", "0", "--scenario", "tiny", "--monte-carlo", "--confidence", "1"],
     "argument --confidence"),
    (["evaluate", "--fixed", "7", "--scenario", "tiny"], "--fixed 7: scenario 'tiny' has speed levels 0..1"),
    (["solve", "tiny", "--objective", "discounted", "--gamma", "nan"], "argument --gamma"),
    (["compare", "--scenario", "tiny", "--seeds", "0"], "argument --seeds"),
    (["experiments", "--out", "{tmp}/e", "--z", "inf"], "argument --z"),
    (["export", "{tmp}/none", "--format", "table", "--out", "{tmp}/t.json"], "not a policy artifact"),
])
def test_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str],
                     message: str) -> None:
    (tmp_path / "file").write_text("a file, not a directory")
    assert message in error_of(capsys, *(a.replace("{tmp}", str(tmp_path)) for a in argv))


def test_export_to_an_unwritable_place(artifact: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = error_of(capsys, "export", str(artifact), "--format", "table", "--out", str(artifact))
    assert "is a directory, expected a file" in line
    line = error_of(capsys, "export", str(artifact), "--format", "table", "--out", "/proc/t.json")
    assert "cannot write" in line


def test_no_nan_in_printed_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A world where a figure is not a number still prints strict JSON (NaN becomes null)."""
    path = scenario_file(tmp_path, TINY.replace("p = [0.05, 0.6]", "p = [0.0, 0.0]"))
    assert main(["evaluate", "--fixed", "0", "--scenario", path, "--json"]) == 0
    out = capsys.readouterr().out

    def refuse(name: str) -> None:
        raise AssertionError(f"{name} in printed JSON: {out}")

    json.loads(out, parse_constant=refuse)


def test_json_out_has_null_for_what_is_not_a_number() -> None:
    from policies.io.finite_json import dumps_finite

    text = dumps_finite({"gain": float("nan"), "ci": (float("-inf"), 1.5), "nested": [{"x": float("inf")}]})
    assert json.loads(text) == {"gain": None, "ci": [None, 1.5], "nested": [{"x": None}]}


def test_the_shipped_scenarios_stay_within_the_limits(tmp_path: Path) -> None:
    for name in ("paper", "tiny"):
        shutil.copy(SHIPPED_DIR / f"{name}.toml", tmp_path / f"{name}.toml")
        assert main(["solve", str(tmp_path / f"{name}.toml"), "--objective", "average"]) == 0


@pytest.mark.parametrize("level", [1.7, True, "1", None, [1], 2**64])
def test_table_levels_that_are_not_integers(artifact: Path, capsys: pytest.CaptureFixture[str],
                                            tmp_path: Path, level: object) -> None:
    from policies.artifacts.table import actions_checksum
    from policies.artifacts.table_policy import TableError, TablePolicy

    table = tmp_path / "table.json"
    assert main(["export", str(artifact), "--format", "table", "--out", str(table)]) == 0
    capsys.readouterr()
    document = json.loads(table.read_text())
    document["actions"][3][2] = level
    document["actions_sha256"] = actions_checksum(document["actions"])  # a forger computes it too
    table.write_text(json.dumps(document))
    with pytest.raises(TableError, match=r"actions\[3\]\[2\] = .* is not an integer speed level"):
        TablePolicy.load(table)


@pytest.mark.parametrize("content", ["/dev/zero", "[" * 10_000, "{"])
def test_tables_that_cannot_be_read(tmp_path: Path, content: str) -> None:
    from policies.artifacts.table_policy import TableError, TablePolicy

    table = tmp_path / "table.json"
    if content == "/dev/zero":
        table.symlink_to(content)
    else:
        table.write_text(content)
    with pytest.raises(TableError, match="cannot read the policy table"):
        TablePolicy.load(table)
