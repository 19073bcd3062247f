"""SIGTERM to a companion docked at the station for a swap, its autopilot already gone.

The mock is killed (SIGKILL: no last word on the link) while the vehicle sits on the station waiting
for its battery; the companion is then told to stop. It must exit within `EXIT_BOUND_S` whatever the
dead link does, with every packet it received in its store, and say so in its log.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import pytest
from companion_process import CompanionProcess, wait_until
from mock_autopilot import MockAutopilot
from mqtt_broker import MosquittoBroker
from mqtt_listener import MqttListener

from companion.ports import free_port
from companion.vehicle.interface import COMMAND_ANSWER_S

pytestmark = pytest.mark.e2e

SPEEDUP = 2.0
SEED = 7
"""Its first swap takes 19 slots (`sitl_mock.station`, common random numbers): 9.5 s of wall time
docked, for the test to see the docking and kill the mock before the swap."""
EXIT_BOUND_S = COMMAND_ANSWER_S + 5.0
"""One command's bound (a hand back in HOLD) and the MQTT services' drains (measured: 0.7–1.2 s in all)."""


def test_sigterm_docked_for_a_swap_with_the_autopilot_gone_exits_in_bounded_time_keeping_every_packet(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    mosquitto: MosquittoBroker, tiny_policy: Path,
) -> None:
    port = free_port()
    ground = MqttListener(mosquitto.url, "fastorslow/uav/swap/#")
    companion = companion_factory(port, tiny_policy, mqtt=mosquitto.url, extra=["--uav-id", "swap"])
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny", speedup=SPEEDUP,
                                  seed=SEED, mqtt=mosquitto.url)
    try:
        wait_until(lambda: any(e.get("kind") == "return_to_charge" and e.get("phase") == "charging"
                               for e in ground.on("event")), 60, "the companion docked for a swap")
    finally:
        ground.stop()
    status = mock.status()
    assert status["landed_state"] == "ON_GROUND" and status["battery_swaps"] == 0, status
    # The nodes fall silent and their last packets leave the mock; the companion stores each one.
    assert mock.control({"fault": "iot_stop"})["ok"]
    wait_until(lambda: mock.status()["packets_pending"] == 0, 30, "the mock's last packets out")
    published = int(mock.status()["packets_published"])
    assert published > 0
    wait_until(lambda: companion.stored_packets() == published, 30,
               f"the companion to store all {published} packets")

    assert mock.process is not None
    mock.process.kill()
    mock.process.wait()
    assert mock.events("battery_swapped") == []  # killed docked, waiting for the swap
    wait_until(lambda: "Heartbeats from system 1 timed out" in companion.stderr(), 30,
               "the companion's link to notice the autopilot is gone")

    companion.terminate()
    signalled = time.monotonic()
    code = companion.wait(timeout=EXIT_BOUND_S)
    took = time.monotonic() - signalled
    log = companion.stderr()
    assert code == 0, log[-3000:]
    print(f"exited {took:.2f} s after SIGTERM (bound {EXIT_BOUND_S:g} s)")
    summary = companion.summary()
    assert summary["outcome"] == "stopped:SIGTERM"
    assert summary["packets_stored"] == published == companion.stored_packets()
    assert "SIGTERM: ending the flight" in log
    assert f"packet store {companion.store} flushed and closed: {published} packets kept" in log
