"""The `policies` command line: the exact commands of issue 2, their JSON, and exit status 2 on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from policies.artifacts.artifact import read_artifact
from policies.cli import main
from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import exact_figures, model_of
from policies.exact.solver import solve_average
from policies.world.model import PAPER
from policies.world.scenario import SHIPPED_DIR


def run_json(capsys, *argv, world="paper"):
    """Run a command in `world` (these tests hold the paper's world to its figures)."""
    if argv[0] in ("solve", "evaluate", "train", "compare"):
        argv = (*argv, "--world", world)
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_solve_average_prints_the_optimums_exact_figures(capsys, paper):
    out = run_json(capsys, "solve", "paper", "--objective", "average", "--json")
    assert set(out) >= {"gain", "throughput", "energy_per_slot", "value_start", "seconds"}
    assert out["gain"] == pytest.approx(solve_average(model_of(paper, PAPER)).gain, rel=1e-12)
    assert out["gain"] > 15.5493


def test_solve_discounted_writes_an_artifact(tmp_path, capsys, paper):
    art = tmp_path / "disc"
    out = run_json(capsys, "solve", "paper", "--objective", "discounted", "--out", str(art), "--json")
    read = read_artifact(art, paper)
    assert read.manifest["algorithm"] == "exact-discounted"
    assert read.manifest["objective"] == "discounted"
    figures = exact_figures(paper, read.actions, PAPER)
    assert out["value_start"] == pytest.approx(figures.value_start)
    assert out["gain"] == pytest.approx(figures.gain)


def test_evaluate_fixed_with_monte_carlo(capsys):
    out = run_json(
        capsys,
        "evaluate",
        "--fixed",
        "1",
        "--scenario",
        "paper",
        "--monte-carlo",
        "--runs",
        "40",
        "--slots",
        "3000",
        "--seed",
        "2",
        "--json",
    )
    assert out["gain"] == pytest.approx(14.0392, abs=5e-5)
    assert set(out) >= {"throughput", "energy_per_slot", "value_start"}
    mc = out["monte_carlo"]
    assert mc["ci_low"] <= out["gain"] <= mc["ci_high"]


def test_evaluate_an_artifact_with_another_charging_time(tmp_path, capsys, paper):
    art = tmp_path / "a"
    run_json(capsys, "solve", "paper", "--objective", "average", "--out", str(art), "--json")
    out = run_json(capsys, "evaluate", str(art), "--scenario", "paper", "--charging-time", "20", "--json")
    policy = read_artifact(art).actions
    assert out["gain"] == pytest.approx(exact_figures(paper.with_charging_time(20), policy, PAPER).gain)


def test_train_qlearning_then_export_a_table(tmp_path, capsys, tiny):
    art = tmp_path / "q"
    out = run_json(
        capsys,
        "train",
        "qlearning",
        "--scenario",
        "tiny",
        "--steps",
        "20000",
        "--seed",
        "1",
        "--out",
        str(art),
        "--no-progress",
        "--envs",
        "32",
        "--json",
    )
    read = read_artifact(art, tiny)
    assert read.manifest["algorithm"] == "qlearning"
    assert read.manifest["seed"] == 1
    assert read.manifest["hyperparameters"]["envs"] == 32
    assert read.manifest["hyperparameters"]["gamma"] == 0.9
    assert out["gain"] == pytest.approx(exact_figures(tiny, read.actions, PAPER).gain)

    table = tmp_path / "table.json"
    assert main(["export", str(art), "--format", "table", "--out", str(table)]) == 0
    doc = json.loads(table.read_text())
    assert doc["scenario"] == tiny.to_dict()
    actions = np.array(doc["actions"])
    assert actions.shape == (tiny.G, tiny.E + 1)
    assert np.array_equal(actions, read.actions)


def test_the_same_seed_trains_the_same_policy(tmp_path, capsys):
    tables = []
    for name in ("a", "b"):
        argv = [
            "train",
            "qlearning",
            "--scenario",
            "tiny",
            "--steps",
            "5000",
            "--seed",
            "9",
            "--out",
            str(tmp_path / name),
            "--no-progress",
        ]
        assert main(argv) == 0
        tables.append(read_artifact(tmp_path / name).actions)
    assert np.array_equal(*tables)


@pytest.fixture
def bad_scenario(tmp_path) -> Path:
    text = (
        (SHIPPED_DIR / "paper.toml")
        .read_text()
        .replace("p = [0.1, 0.25, 0.6, 0.15]", "p = [0.1, 2.0, 0.6, 0.15]")
    )
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "argv",
    [
        ["solve", "{bad}", "--objective", "average"],
        ["evaluate", "--fixed", "0", "--scenario", "{bad}"],
        ["train", "qlearning", "--scenario", "{bad}", "--steps", "10", "--seed", "0", "--out", "{tmp}/x"],
    ],
)
def test_a_bad_scenario_file_is_one_line_and_exit_status_2(capsys, bad_scenario, tmp_path, argv):
    argv = [a.format(bad=bad_scenario, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"{bad_scenario}: iot.p[1]: expected a probability in [0, 1], got 2.0" in err


def test_an_artifact_for_another_world_is_refused(tmp_path, capsys, bad_scenario):
    art = tmp_path / "a"
    run_json(capsys, "solve", "paper", "--objective", "average", "--out", str(art), "--json")
    other = tmp_path / "slow-charger.toml"
    other.write_text(
        (SHIPPED_DIR / "paper.toml").read_text().replace("mean_slots = 10.0", "mean_slots = 15.0")
    )
    assert main(["evaluate", str(art), "--scenario", str(other)]) == 2
    err = capsys.readouterr().err
    assert "charging.mean_slots: artifact 10.0, scenario 15.0" in err
    assert (
        main(
            [
                "export",
                str(art),
                "--format",
                "table",
                "--out",
                str(tmp_path / "t.json"),
                "--scenario",
                str(other),
            ]
        )
        == 2
    )


def test_usage_errors_exit_2(capsys):
    assert main(["evaluate", "--fixed", "3", "--scenario", "paper"]) == 2
    assert "speed levels 0..2" in capsys.readouterr().err
    assert main(["evaluate", "--fixed", "0"]) == 2
    assert main(["solve", "paper"]) == 2  # --objective is required
    assert main(["export", "/nonexistent", "--format", "table", "--out", "x.json"]) == 2
    assert "not a policy artifact" in capsys.readouterr().err


def test_python_dash_m_policies_runs_without_a_traceback(bad_scenario, tiny):
    ok = subprocess.run(
        [sys.executable, "-m", "policies", "evaluate", "--fixed", "0", "--scenario", "tiny",
         "--world", "paper", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert ok.returncode == 0, ok.stderr
    gain = exact_figures(tiny, fixed_speed(tiny, 0), PAPER).gain
    assert json.loads(ok.stdout)["gain"] == pytest.approx(gain)
    bad = subprocess.run(
        [sys.executable, "-m", "policies", "solve", str(bad_scenario), "--objective", "discounted"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2
    assert "Traceback" not in bad.stderr
    assert bad.stderr.strip().count("\n") == 0
    assert str(bad_scenario) in bad.stderr and "iot.p[1]" in bad.stderr
