"""`companion demo --adapt --world TRUE --scenario PRIOR`: learning in flight, mock and mosquitto."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mqtt_broker import MosquittoBroker
from mqtt_listener import MqttListener

from policies.adapt import rotated_rates
from policies.estimate import to_toml
from policies.world.scenario import load

pytestmark = pytest.mark.e2e


def test_adaptive_demo_learns_the_true_rates_and_calibrate_reproduces_them(
        tmp_path: Path, mosquitto: MosquittoBroker) -> None:
    prior = tmp_path / "prior.toml"
    prior.write_text(to_toml(rotated_rates(load("tiny"))))  # believes p = (0.6, 0.05); truth (0.05, 0.6)
    out = tmp_path / "demo"
    listener = MqttListener(mosquitto.url, "fastorslow/uav/demo/event")  # the demo's one UAV is `demo`
    try:
        done = subprocess.run(
            [sys.executable, "-m", "companion", "demo", "--scenario", str(prior), "--world", "tiny",
             "--adapt", "--charges", "4", "--speedup", "5", "--mqtt", mosquitto.url, "--out", str(out),
             "--json"],
            capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr[-3000:]
        summary = json.loads(done.stdout.strip().splitlines()[-1])
        assert summary["outcome"] == "done" and summary["charges"] == 4
        assert summary["packets_stored"] == summary["packets_published"] > 0
        # The start's plan, then one per charge: all but the last adopted in flight.
        assert summary["policy_updates"] == 4 and summary["policy"] == "adaptive:4"
        deadline = time.monotonic() + 10.0
        while len(listener.on("event")) < 1 or sum(
                e.get("kind") == "policy_update" for e in listener.on("event")) < 4:
            assert time.monotonic() < deadline, "policy_update events did not all arrive"
            time.sleep(0.05)
    finally:
        listener.stop()
    updates = [e for e in listener.on("event") if e.get("kind") == "policy_update"]
    assert [u["update"] for u in updates] == [1, 2, 3, 4]
    keys = {"predicted_gain", "p_estimate", "p_interval", "swap_slots", "energy_per_slot"}
    assert keys <= updates[-1].keys()
    # Rotated prior, corrected in flight: the dense cell is now believed denser than the sparse one.
    p = summary["p_estimate"]
    assert p[1] > p[0] and all(lo <= x <= hi for x, (lo, hi) in zip(p, summary["p_interval"], strict=True))
    assert summary["adapted_gain_true"] > summary["prior_gain_true"]
    assert summary["final_plan_gain_true"] >= 0.99 * summary["optimal_gain_true"]
    # The slot log alone gives the online estimates, exactly.
    calibrated = tmp_path / "calibrated.toml"
    offline = subprocess.run(
        [sys.executable, "-m", "policies", "calibrate", str(out / "slots.jsonl"), "--scenario", str(prior),
         "--out", str(calibrated), "--json"], capture_output=True, text=True, timeout=60)
    assert offline.returncode == 0, offline.stderr[-2000:]
    document = json.loads(offline.stdout.strip().splitlines()[-1])
    assert document["p_estimate"] == summary["p_estimate"]
    assert document["p_interval"] == summary["p_interval"]
    assert load(calibrated).iot.p == tuple(summary["p_estimate"])
