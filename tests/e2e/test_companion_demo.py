"""`companion demo --json`, the main job, as a user runs it (a quick world: tiny at speedup 5)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.e2e

KEYS = {"slots", "charges", "packets_published", "packets_stored", "realized_gain", "realized_gain_ci95",
        "expected_gain", "expected_gain_paper", "cycles", "away_slots_mean", "expected_gain_as_flown",
        "setpoint_hz"}


def demo(out: Path, *args: str) -> tuple[dict[str, Any], str]:
    done = subprocess.run(
        [sys.executable, "-m", "companion", "demo", "--scenario", "tiny", "--speedup", "5", "--out", str(out),
         "--json", *args], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-3000:]
    summary: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return summary, done.stdout


def swap_slots(out: Path) -> list[int]:
    records = [json.loads(line) for line in (out / "truth.jsonl").read_text().splitlines()]
    return [r["slots"] for r in records
            if r.get("kind") == "event" and r.get("event") == "battery_swapped"]


def test_the_demo_flies_two_battery_cycles_and_prints_its_summary_as_json(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    summary, stdout = demo(out)
    assert summary.keys() >= KEYS
    assert summary["outcome"] == "done"
    assert summary["charges"] == 2 and summary["battery_swaps"] == 2
    assert summary["packets_stored"] == summary["packets_published"] > 0
    assert summary["away_slots_mean"] > 1
    assert summary["realized_gain"] > 0
    # The flight world charges for the time away; the paper's promise does not (docs/flight-world.md).
    assert summary["expected_gain"] < summary["expected_gain_paper"]
    assert summary["expected_gain_as_flown"] < summary["expected_gain_paper"]  # more time away, less gain
    assert summary["setpoint_hz"] >= 20
    assert summary["policy"].endswith("tiny-d3ql-average")  # the shipped policy
    assert (out / "flight.png").stat().st_size > 10_000
    assert (out / "truth.jsonl").exists() and (out / "slots.jsonl").exists()
    # The table came first, for a person.
    assert "realized_gain" in stdout.splitlines()[0] or "slots" in stdout.splitlines()[0]
    # Two complete battery cycles that add up to the flight, and the interval around their ratio.
    cycles = summary["cycles"]
    assert len(cycles) == 2 and all(c["complete"] for c in cycles)
    assert sum(c["route_slots"] + c["away_slots"] for c in cycles) == summary["slots"]
    assert sum(c["reward"] for c in cycles) / summary["slots"] == pytest.approx(summary["realized_gain"])
    low, high = summary["realized_gain_ci95"]
    assert low <= summary["realized_gain"] <= high

    # A fixed speed flown with the same seed: level 0 in every slot, the same swap times (the mock's
    # common random numbers), its own figures.
    fixed_out = tmp_path / "fixed"
    fixed, _ = demo(fixed_out, "--policy", "fixed:0")
    assert fixed["policy"] == "fixed:0" and fixed["outcome"] == "done"
    levels = {json.loads(line)["speed_level"] for line in (fixed_out / "slots.jsonl").read_text().splitlines()
              if json.loads(line)["kind"] == "route"}
    assert levels == {0}
    assert swap_slots(fixed_out) == swap_slots(out) and len(swap_slots(out)) == 2
    assert fixed["packets_stored"] == fixed["packets_published"] > 0
    # The ground station stored every packet.
    assert summary["ground_packets"] == summary["packets_stored"]
    assert summary["uavs"]["demo"]["packets_stored"] == summary["packets_stored"]


def test_the_demo_flies_a_fleet_into_one_ground_station(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    done = subprocess.run(
        [sys.executable, "-m", "companion", "demo", "--scenario", "tiny", "--speedup", "5", "--uavs", "2",
         "--charges", "1", "--out", str(out), "--json"], capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    uavs = summary["uavs"]
    assert set(uavs) == {"uav1", "uav2"}
    for uav in uavs.values():
        assert uav["outcome"] == "done" and uav["charges"] == 1
        assert uav["packets_stored"] == uav["packets_published"] > 0
    assert summary["ground_packets"] == sum(uav["packets_stored"] for uav in uavs.values())
    assert (out / "uav1" / "flight.png").exists() and (out / "uav2" / "flight.png").exists()
    # The dashboard's URL was said while they flew (stderr: stdout is the summary's).
    assert f"ground station dashboard: {summary['dashboard']}" in done.stderr


def test_a_bad_fleet_size_is_one_line_and_exit_2(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "companion", "demo", "--uavs", "0", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == ["companion demo: error: --uavs 0: fly 1 to 16 UAVs"]
