"""The policy the companion flies: loaded from an artifact or a table export, refused for another world."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from companion.flight.speed_policy import PolicyLoadError, SpeedPolicy
from policies.artifacts.artifact import read_artifact, write_artifact
from policies.artifacts.table import write_table
from policies.exact.baselines import fixed_speed
from policies.world.scenario import load

TINY = load("tiny")


@pytest.fixture
def artifact(tmp_path: Path) -> Path:
    actions = fixed_speed(TINY, 1)
    actions[3, 5] = 0
    return write_artifact(tmp_path / "tiny-fixed", TINY, actions, algorithm="fixed-speed",
                          objective="average", hyperparameters={"level": 1}, steps=None, seed=None)


def test_artifact_and_table_give_the_same_decisions(artifact: Path, tmp_path: Path) -> None:
    table = write_table(read_artifact(artifact), tmp_path / "tiny.json")
    for policy in (SpeedPolicy.load(artifact, TINY), SpeedPolicy.load(table, TINY)):
        assert policy.speed_level(3, 5) == 0
        assert policy.speed_level(3, 6) == 1
        assert policy.speed_level(0, TINY.E) == 1


def test_a_policy_for_another_world_is_refused_saying_what_differs(artifact: Path, tmp_path: Path) -> None:
    with pytest.raises(PolicyLoadError, match=r"charging\.mean_slots"):
        SpeedPolicy.load(artifact, TINY.with_charging_time(9.0))
    table = write_table(read_artifact(artifact), tmp_path / "tiny.json")
    with pytest.raises(PolicyLoadError, match=r"charging\.mean_slots"):
        SpeedPolicy.load(table, TINY.with_charging_time(9.0))


def test_a_damaged_table_is_refused(artifact: Path, tmp_path: Path) -> None:
    table = write_table(read_artifact(artifact), tmp_path / "tiny.json")
    document = json.loads(table.read_text())
    document["actions"][0][1] = 0
    table.write_text(json.dumps(document))
    with pytest.raises(PolicyLoadError, match="checksum"):
        SpeedPolicy.load(table, TINY)
    with pytest.raises(PolicyLoadError, match="speed levels"):
        SpeedPolicy(np.full((TINY.G, TINY.E + 1), 7), TINY)


def test_fixed_level_flies_one_speed_everywhere() -> None:
    policy = SpeedPolicy.from_argument("fixed:1", TINY)
    assert policy.source == "fixed:1"
    assert np.array_equal(policy.actions, fixed_speed(TINY, 1))
    assert {policy.speed_level(g, e) for g in range(TINY.G) for e in range(1, TINY.E + 1)} == {1}


@pytest.mark.parametrize(("text", "message"), [
    ("fixed:2", r"fixed:2: speed level outside 0\.\.1 \(scenario tiny: speeds_mps \[5\.0, 10\.0\]\)"),
    ("fixed:-1", r"fixed:-1: expected fixed:LEVEL"),
    ("fixed:", r"fixed:: expected fixed:LEVEL"),
    ("fixed:fast", r"fixed:fast: expected fixed:LEVEL with LEVEL a speed level 0\.\.1"),
])
def test_a_bad_fixed_level_is_refused_naming_it(text: str, message: str) -> None:
    with pytest.raises(PolicyLoadError, match=message):
        SpeedPolicy.from_argument(text, TINY)


def test_anything_else_is_a_policy_file(artifact: Path) -> None:
    assert SpeedPolicy.from_argument(str(artifact), TINY).speed_level(3, 5) == 0


def test_a_policy_made_in_the_paper_world_is_refused_unless_asked(tmp_path):
    art = write_artifact(tmp_path / "paper-world", TINY, fixed_speed(TINY, 1), algorithm="fixed-speed",
                         objective="average", hyperparameters={}, steps=None, seed=None, world="paper")
    with pytest.raises(PolicyLoadError, match=r"made in the paper world, but scenario tiny is flown in the "
                                              r"flight world \(pass --fly-any-world"):
        SpeedPolicy.load(art, TINY)
    assert SpeedPolicy.load(art, TINY, any_world=True).speed_level(0, 5) == 1
