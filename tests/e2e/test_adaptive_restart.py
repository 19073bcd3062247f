"""`companion fly --adapt` restarted on the same store goes on learning: two flights against the mock,
through real sockets and a real mosquitto, the second starting from what the first saved."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from builders import adaptive_tiny
from companion_process import CompanionProcess, wait_until
from mock_autopilot import MockAutopilot
from mqtt_broker import MosquittoBroker
from mqtt_listener import MqttListener

from companion.adapt import EstimateStore
from companion.ports import free_port
from policies.adapt import rotated_rates
from policies.estimate import FlightEstimator, read_slot_log, to_toml
from policies.world.scenario import load

pytestmark = pytest.mark.e2e

SPEEDUP = 5.0


def fly(companion_factory: Callable[..., CompanionProcess],
        mock_autopilot_factory: Callable[..., MockAutopilot], broker: MosquittoBroker, prior: Path,
        truth: Path, store: Path, seed: int) -> CompanionProcess:
    """One adaptive flight of one battery cycle: the companion believes `prior`, the mock flies `truth`."""
    port = free_port()
    companion = companion_factory(port, None, scenario=str(prior), mqtt=broker.url, store=store,
                                  extra=["--adapt", "--charges", "1", "--uav-id", "learner"])
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario=str(truth), speedup=SPEEDUP,
                                  seed=seed, mqtt=broker.url)
    assert companion.wait(timeout=120) == 0, companion.stderr()[-3000:]
    mock.stop()  # hovering over the route it would go on publishing its nodes' packets
    summary = companion.summary()
    assert summary["outcome"] == "done" and summary["packets_quarantined"] == 0
    return companion


def offline(prior: Path, *logs: Path) -> FlightEstimator:
    """The estimator fed the flights' slot logs in order, as `policies calibrate` feeds it."""
    estimator = FlightEstimator(load(prior))
    for log in logs:
        estimator.new_flight()
        estimator.observe_all([record for _, record in read_slot_log(log)])
    return estimator


def test_a_restarted_companion_goes_on_from_the_estimates_in_its_store(
        tmp_path: Path, mosquitto: MosquittoBroker, companion_factory: Callable[..., CompanionProcess],
        mock_autopilot_factory: Callable[..., MockAutopilot]) -> None:
    truth = adaptive_tiny()
    true_file, prior = tmp_path / "true.toml", tmp_path / "prior.toml"
    true_file.write_text(to_toml(truth))
    believed = rotated_rates(truth)
    prior.write_text(to_toml(believed))
    store = tmp_path / "store.sqlite"

    first = fly(companion_factory, mock_autopilot_factory, mosquitto, prior, true_file, store, seed=1)
    after_first = offline(prior, first.slot_log)
    saved = EstimateStore(store).load(believed.name)
    assert saved is not None and saved["records"] == after_first.records
    assert saved["packets"] == after_first.state()["packets"] and sum(saved["slots"]) > 0

    listener = MqttListener(mosquitto.url, "fastorslow/uav/learner/event")
    try:
        second = fly(companion_factory, mock_autopilot_factory, mosquitto, prior, true_file, store, seed=2)

        def told() -> bool:
            kinds = [e.get("kind") for e in listener.on("event")]
            return "estimates_restored" in kinds and "policy_update" in kinds
        wait_until(told, timeout=10, what="the estimates_restored and policy_update events")
    finally:
        listener.stop()
    events = listener.on("event")
    restored = next(e for e in events if e["kind"] == "estimates_restored")
    assert restored["records"] == after_first.records
    assert restored["p_estimate"] == list(after_first.estimates().p)
    # The second flight's first table is planned from the first flight's estimates, not the prior's.
    updates = [e for e in events if e["kind"] == "policy_update"]
    start = next(u for u in updates if u["update"] == 1)
    assert start["reason"] == "start"
    assert start["p_estimate"] == [round(p, 6) for p in after_first.estimates().p]
    assert start["cell_slots"] == [c.slots for c in after_first.estimates().cells]
    assert start["p_estimate"] != [round(p, 6) for p in believed.iot.p]
    # And it went on: what it saved is both flights' slot logs, one after the other, exactly.
    both = offline(prior, first.slot_log, second.slot_log)
    again = FlightEstimator(believed)
    saved = EstimateStore(store).load(believed.name)
    assert saved is not None
    again.restore(saved)
    assert again.estimates() == both.estimates()
    assert all(b > a for a, b in zip(after_first.state()["slots"], saved["slots"], strict=True))
    # `policies calibrate` on the two logs says the same.
    done = subprocess.run([sys.executable, "-m", "policies", "calibrate", str(first.slot_log),
                           str(second.slot_log), "--scenario", str(prior), "--json"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["p_estimate"] == list(both.estimates().p)
