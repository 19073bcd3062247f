"""`--adapt` and `--world` on the command line: bad input is refused before anything connects."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.cli import main
from policies.estimate import to_toml
from policies.world.scenario import from_dict, load


def test_adapt_needs_a_broker(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fly", "--scenario", "tiny", "--adapt"]) == 2
    assert "--adapt needs --mqtt" in capsys.readouterr().err


def test_fly_needs_a_policy_or_adapt(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fly", "--scenario", "tiny", "--mqtt", "mqtt://127.0.0.1:1"]) == 2
    assert "--policy is required" in capsys.readouterr().err


@pytest.mark.parametrize(("extra", "named"), [(["--prior", "uniform"], "--prior"),
                                             (["--replan-every", "5"], "--replan-every"),
                                             (["--learn-energy"], "--learn-energy")])
def test_learning_options_need_adapt(extra: list[str], named: str,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fly", "--scenario", "tiny", "--policy", "x.json", *extra]) == 2
    assert f"{named} applies to --adapt only" in capsys.readouterr().err


def test_bad_adapt_values(capsys: pytest.CaptureFixture[str]) -> None:
    base = ["fly", "--scenario", "tiny", "--mqtt", "mqtt://127.0.0.1:1", "--adapt"]
    assert main([*base, "--replan-every", "0"]) == 2
    assert "--replan-every" in capsys.readouterr().err
    assert main([*base, "--prior", "uniform", "--prior-weight", "3"]) == 2
    assert "--prior-weight" in capsys.readouterr().err


def test_demo_world_must_fly_the_same_route(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = load("tiny").to_dict()
    d["iot"]["p"] = [0.5, 0.5]  # may differ
    d["uav"]["battery_units"] = 20  # must not
    d["flight"]["station_ned"] = [1.0, 1.0]  # must not
    world = tmp_path / "world.toml"
    world.write_text(to_toml(from_dict(d)))
    assert main(["demo", "--scenario", "tiny", "--world", str(world), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "must fly the same route" in err and "uav.battery_units" in err and "flight.station_ned" in err
    assert "iot.p" not in err
    assert not (tmp_path / "o").exists()  # refused before anything was made
