"""The interim main job prints the comparison table with the exact optimum on top."""

from __future__ import annotations

from policies.study.demo import main


def test_demo_prints_every_policy_against_the_optimum(capsys):
    assert main(["--scenario", "tiny", "--qlearning-steps", "20000", "--no-progress"]) == 0
    out = capsys.readouterr().out
    for row in (
        "exact optimum, average reward",
        "exact optimum, discounted",
        "fixed speed 0",
        "fixed speed 1",
        "Q-learning",
    ):
        assert row in out
    optimum_row = next(line for line in out.splitlines() if line.startswith("exact optimum, average"))
    assert optimum_row.endswith("100.0%")


def test_demo_bad_scenario_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 3\n")
    assert main(["--scenario", str(bad)]) == 2
    assert "name: expected a string" in capsys.readouterr().err
