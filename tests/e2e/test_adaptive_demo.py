"""`companion demo --adapt --world TRUE --scenario PRIOR`: learning in flight, mock and mosquitto."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from builders import adaptive_tiny
from mqtt_broker import MosquittoBroker
from mqtt_listener import MqttListener

from policies.adapt import exact_gain, rotated_rates, solve_optimum
from policies.estimate import to_toml
from policies.world.scenario import from_dict, load

pytestmark = pytest.mark.e2e


def test_adaptive_demo_learns_the_true_rates_and_calibrate_reproduces_them(
        tmp_path: Path, mosquitto: MosquittoBroker) -> None:
    truth = adaptive_tiny()  # tiny with room for its speeds to matter in the flight world
    true_file = tmp_path / "true.toml"
    true_file.write_text(to_toml(truth))
    prior = tmp_path / "prior.toml"
    prior.write_text(to_toml(rotated_rates(truth)))  # believes p = (0.9, 0.02); truth (0.02, 0.9)
    out = tmp_path / "demo"
    listener = MqttListener(mosquitto.url, "fastorslow/uav/demo/event")  # the demo's one UAV is `demo`
    try:
        done = subprocess.run(
            [sys.executable, "-m", "companion", "demo", "--scenario", str(prior), "--world", str(true_file),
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
            # The demo's reporter gives its queued events 3 s to reach the broker as it stops; when
            # they did not, its stderr says so ("could not say offline").
            assert time.monotonic() < deadline, ("policy_update events did not all arrive",
                                                 done.stderr[-3000:])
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
    # Judged exactly in the flight world of the truth, the world the companion flies and re-plans in.
    assert summary["replan_world"] == "flight" and all(u["world"] == "flight" for u in updates)
    optimum = exact_gain(truth, solve_optimum(truth, "flight"), "flight")
    assert summary["optimal_gain_true"] == pytest.approx(optimum, rel=1e-12)
    assert summary["prior_gain_true"] < 0.6 * optimum  # the rotated belief flies the dense cell fast
    assert summary["adapted_gain_true"] > summary["prior_gain_true"]
    assert summary["final_plan_gain_true"] >= 0.99 * summary["optimal_gain_true"]
    # Each update's prediction is the flight world's exact gain of its table in the world then believed.
    last = updates[-1]
    believed = truth.to_dict()
    believed["iot"]["p"] = last["p_planned"]
    believed["charging"]["mean_slots"] = last["charging_mean_slots"]
    table = solve_optimum(from_dict(believed), "flight")
    assert last["predicted_gain"] == pytest.approx(exact_gain(from_dict(believed), table, "flight"), abs=1e-5)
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
