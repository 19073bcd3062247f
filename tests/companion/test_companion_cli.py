"""`companion fly` and `companion demo` refuse bad input with one clear error naming what was wrong
(exit 2), before connecting or starting anything."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.cli import main
from policies.artifacts.artifact import write_artifact
from policies.exact.baselines import fixed_speed
from policies.world.scenario import load


@pytest.fixture
def tiny_artifact(tmp_path: Path) -> Path:
    tiny = load("tiny")
    return write_artifact(tmp_path / "tiny", tiny, fixed_speed(tiny, 0), algorithm="fixed-speed",
                          objective="average", hyperparameters={"level": 0}, steps=None, seed=None)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenario", "nowhere"], "nowhere"),
        (["--scenario", "paper"], "route.cells: artifact 2, scenario 4"),
        (["--scenario", "tiny", "--mqtt", "http://x"], "scheme 'http'"),
        (["--scenario", "tiny", "--mqtt", "mqtt://127.0.0.1:1", "--ground-mqtt", "mqtt://h:x"],
         "mqtt://h:x"),
        (["--scenario", "tiny", "--ground-mqtt", "mqtt://127.0.0.1:1883"], "--ground-mqtt needs --mqtt"),
    ],
)
def test_bad_input_is_refused_with_a_message_naming_it(
    args: list[str], message: str, tiny_artifact: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["fly", "--policy", str(tiny_artifact), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("companion: error: ")
    assert message in err


def test_a_missing_policy_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "no-such-policy.json"
    assert main(["fly", "--scenario", "tiny", "--policy", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err


@pytest.mark.parametrize("policy", ["fixed:2", "fixed:x"])
def test_a_bad_fixed_level_is_refused_before_connecting(
        policy: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # No autopilot listens on this link: refusing takes no time, connecting would wait for one.
    assert main(["fly", "--scenario", "tiny", "--policy", policy, "--connect", "udpin://0.0.0.0:1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("companion: error: ") and policy in err and len(err.splitlines()) == 1
    assert main(["demo", "--scenario", "tiny", "--policy", policy, "--out", str(tmp_path / "demo")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("companion demo: error: ") and policy in err and len(err.splitlines()) == 1
    assert not (tmp_path / "demo" / "truth.jsonl").exists()  # the mock never started
