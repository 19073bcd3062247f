"""Scenario files: the shipped ones load; every bad file gets one line naming file, key, expectation."""

from __future__ import annotations

import re
import tomllib

import pytest

from policies.world.scenario import SHIPPED_DIR, ScenarioError, from_dict, load, shipped

PAPER_TEXT = (SHIPPED_DIR / "paper.toml").read_text()


def test_shipped_scenarios_load_with_the_papers_numbers():
    assert {"paper", "tiny"} <= set(shipped())
    paper = load("paper")
    assert (paper.N, paper.L, paper.G, paper.A, paper.E) == (4, 12, 48, 3, 120)
    assert paper.advance == (1, 2, 3)
    assert paper.iot.p == (0.1, 0.25, 0.6, 0.15)
    assert paper.iot.nodes_per_cell == (16, 16, 16, 16)
    assert (paper.z, paper.gamma) == (10.0, 0.9)


def test_a_path_and_a_name_give_the_same_world(tmp_path):
    copy = tmp_path / "mine.toml"
    copy.write_text(PAPER_TEXT)
    assert load(copy) == load("paper")
    assert load(copy).fingerprint() == load("paper").fingerprint()


def test_round_trip_through_to_dict():
    paper = load("paper")
    assert from_dict(paper.to_dict()) == paper


def test_with_charging_time_changes_only_z():
    paper = load("paper")
    other = paper.with_charging_time(25)
    assert other.z == 25.0
    assert other.to_dict() | {"charging": {"mean_slots": 10.0}} == paper.to_dict()
    assert other.fingerprint() != paper.fingerprint()


def edited(old: str, new: str) -> str:
    assert old in PAPER_TEXT, old
    return PAPER_TEXT.replace(old, new, 1)


BAD_FILES = [
    ("malformed TOML", "cells = = 4", "malformed TOML"),
    ("missing key", edited("omega = 15.0\n", ""), r"reward\.omega: missing required key"),
    ("missing table", edited("[learning]\ngamma = 0.9\n", ""), r"\[learning\]: missing required table"),
    ("unknown key", edited("w2 = 0.5\n", "w2 = 0.5\nw3 = 1.0\n"), r"reward\.w3: unknown key"),
    ("unknown table", PAPER_TEXT + "\n[extra]\nx = 1\n", r"extra: unknown key"),
    (
        "wrong list length",
        edited("p = [0.1, 0.25, 0.6, 0.15]", "p = [0.1, 0.25, 0.6]"),
        r"iot\.p: expected a list of 4 values, got 3",
    ),
    (
        "cost list length",
        edited("energy_cost = [2, 3, 4]", "energy_cost = [2, 3]"),
        r"uav\.energy_cost: expected a list of 3 values, got 2",
    ),
    (
        "probability above 1",
        edited("p = [0.1, 0.25, 0.6, 0.15]", "p = [0.1, 1.25, 0.6, 0.15]"),
        r"iot\.p\[1\]: expected a probability in \[0, 1\], got 1\.25",
    ),
    (
        "negative probability",
        edited("p = [0.1, 0.25, 0.6, 0.15]", "p = [-0.1, 0.25, 0.6, 0.15]"),
        r"iot\.p\[0\]: expected a probability in \[0, 1\]",
    ),
    (
        "speed not a whole number of locations",
        edited("[5.0, 10.0, 15.0]", "[5.0, 7.5, 15.0]"),
        r"uav\.speeds_mps\[1\]: 7\.5 m/s advances 1\.5 locations per slot.*whole number",
    ),
    (
        "zero battery",
        edited("battery_units = 120", "battery_units = 0"),
        r"uav\.battery_units: expected a positive integer, got 0",
    ),
    (
        "negative battery",
        edited("battery_units = 120", "battery_units = -5"),
        r"uav\.battery_units: expected a positive",
    ),
    (
        "zero charging time",
        edited("mean_slots = 10.0", "mean_slots = 0.0"),
        r"charging\.mean_slots: expected a mean charging time of at least 1 slot",
    ),
    (
        "negative charging time",
        edited("mean_slots = 10.0", "mean_slots = -3"),
        r"charging\.mean_slots: expected",
    ),
    ("wrong type", edited("cells = 4", 'cells = "four"'), r"route\.cells: expected an integer, got 'four'"),
    ("boolean for a number", edited("omega = 15.0", "omega = true"), r"reward\.omega: expected"),
    (
        "cell not a whole number of steps",
        edited("location_step_m = 5.0", "location_step_m = 7.0"),
        r"route\.location_step_m: .* whole number of locations",
    ),
    ("gamma of 1", edited("gamma = 0.9", "gamma = 1.0"), r"learning\.gamma: expected a discount in \[0, 1\)"),
    (
        "zero energy cost",
        edited("energy_cost = [2, 3, 4]", "energy_cost = [0, 3, 4]"),
        r"uav\.energy_cost\[0\]: expected a positive integer",
    ),
    (
        "route of the wrong length",
        edited("[60.0, 60.0], [0.0, 60.0]]", "[60.0, 70.0], [0.0, 70.0]]"),
        r"flight\.route_ned: closed route length is 260\.00 m but cells · cell_length_m = 240\.00 m",
    ),
    (
        "unknown flight key",
        edited("battery_reserve = 0.2", "battery_reserve = 0.2\nwind = 3"),
        r"flight\.wind: unknown key",
    ),
]


@pytest.mark.parametrize(("case", "text", "message"), BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_bad_files_get_one_line_naming_file_key_and_expectation(tmp_path, case, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load(path)
    text_of_error = str(info.value)
    assert text_of_error.startswith(str(path)), text_of_error
    assert re.search(message, text_of_error), text_of_error
    assert "\n" not in text_of_error


def test_a_missing_file_is_named():
    with pytest.raises(ScenarioError, match=r"no-such-world\.toml: cannot read scenario file"):
        load("no-such-world.toml")


def test_the_shipped_files_are_valid_toml_with_exactly_the_spec_keys():
    for name in shipped():
        data = tomllib.loads((SHIPPED_DIR / f"{name}.toml").read_text())
        # SPEC's keys, and the flight world's optional [vehicle] (docs/flight-world.md).
        spec = {"name", "route", "iot", "uav", "reward", "charging", "learning", "flight"}
        assert set(data) <= spec | {"vehicle"}
        assert data["name"] == name
