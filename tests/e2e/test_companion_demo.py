"""`companion demo --json`, the main job, as a user runs it (a quick world: tiny at speedup 5)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.e2e

KEYS = {"slots", "charges", "packets_published", "packets_stored", "realized_gain", "expected_gain",
        "away_slots_mean", "expected_gain_as_flown", "setpoint_hz"}


def test_the_demo_flies_two_battery_cycles_and_prints_its_summary_as_json(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    done = subprocess.run(
        [sys.executable, "-m", "companion", "demo", "--scenario", "tiny", "--speedup", "5", "--out", str(out),
         "--json"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])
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
    assert "realized_gain" in done.stdout.splitlines()[0] or "slots" in done.stdout.splitlines()[0]
