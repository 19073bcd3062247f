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
    assert 0 < summary["realized_gain"] < summary["expected_gain"]
    assert summary["expected_gain_as_flown"] < summary["expected_gain"]  # more time away, less gain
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
