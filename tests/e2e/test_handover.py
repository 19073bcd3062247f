"""Who has the vehicle: a pilot taking over, and SIGTERM handing it back in HOLD."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from companion_process import CompanionProcess, wait_until
from mock_autopilot import MockAutopilot
from mqtt_broker import MosquittoBroker

from companion.ports import free_port

pytestmark = pytest.mark.e2e

SPEEDUP = 5.0


def test_a_pilot_taking_over_stops_the_companion_which_never_switches_back(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    tiny_policy: Path,
) -> None:
    port = free_port()
    companion = companion_factory(port, tiny_policy)
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny", speedup=SPEEDUP,
                                  seed=4)
    wait_until(lambda: len(companion.route_slots()) >= 3, timeout=30, what="three slots on the route")
    # The pilot takes a vehicle the companion flies on the route (not one landing or charging: the
    # mock waits for that state itself, however late the test is).
    assert mock.control({"fault": "pilot_takeover", "when": "offboard_over_route"})["ok"]
    wait_until(lambda: taken_over(mock), timeout=30, what="the pilot's takeover")
    taken = time.monotonic()
    # The companion lets go at once: it stops, says why, and hands nothing back (exit code 4).
    assert companion.wait(timeout=5) == 4
    assert time.monotonic() - taken < 3.0
    assert companion.summary()["outcome"] == "pilot_takeover"
    assert "a pilot, a ground station or the autopilot's failsafe has the vehicle" in companion.stderr()
    time.sleep(1.0)
    modes = mock.events("mode")
    pilot = next(i for i, e in enumerate(modes) if e["to"] == "POSCTL")
    assert modes[pilot]["source"] == "pilot"
    # Nothing after it came from the companion: no OFFBOARD again, no HOLD, no LAND.
    assert [e for e in modes[pilot + 1:] if e["source"] == "command"] == []
    assert mock.status()["mode"] == "POSCTL"
    # It never decided another slot after the takeover.
    last_decided = companion.route_slots()[-1]["autopilot_time_s"]
    takeover_t = next(e["t"] for e in mock.events("fault") if e["fault"] == "pilot_takeover")
    assert last_decided <= takeover_t + 1.0

def test_after_a_takeover_no_setpoint_reaches_the_vehicle_though_the_companion_lives_on(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    mosquitto: MosquittoBroker, tiny_policy: Path,
) -> None:
    port = free_port()
    companion = companion_factory(port, tiny_policy, mqtt=mosquitto.url, extra=["--keep-collecting"])
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny", speedup=SPEEDUP,
                                  seed=10, mqtt=mosquitto.url)
    wait_until(lambda: len(companion.route_slots()) >= 3, timeout=30, what="three slots on the route")
    # Streaming is measured, and the pilot takes over, while the companion flies the route in OFFBOARD
    # (landing and charging it streams nothing).
    wait_until(mock.flying_offboard_over_route, timeout=30, what="the vehicle flying OFFBOARD over the route")
    before = mock.status()["setpoints_received"]
    time.sleep(0.2)
    assert mock.status()["setpoints_received"] > before + 10  # streaming (≥ 125 Hz of wall time here)
    assert mock.control({"fault": "pilot_takeover", "when": "offboard_over_route"})["ok"]
    wait_until(lambda: taken_over(mock), timeout=30, what="the pilot's takeover")
    taken = time.monotonic()
    counts: list[tuple[float, int]] = []
    while time.monotonic() - taken < 3.0:
        counts.append((time.monotonic() - taken, mock.status()["setpoints_received"]))
        time.sleep(0.05)
    final = counts[-1][1]
    stopped_at = next(t for t, n in counts if n == final)
    # The companion's stream stops at the next snapshot, MAVSDK's own re-sending at the next heartbeat.
    assert stopped_at < 1.0, counts
    assert companion.process.poll() is None  # still collecting, commanding nothing
    companion.terminate()
    assert companion.wait(timeout=10) == 4

def test_sigterm_hands_the_vehicle_back_in_hold_and_says_offline(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    mosquitto: MosquittoBroker, tiny_policy: Path,
) -> None:
    port = free_port()
    companion = companion_factory(port, tiny_policy, mqtt=mosquitto.url, extra=["--uav-id", "sig1"])
    mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny", speedup=SPEEDUP,
                                  seed=8)
    wait_until(lambda: len(companion.route_slots()) >= 2, timeout=30, what="two slots on the route")
    assert retained_status(mosquitto.url, "sig1")["state"] == "online"
    # SIGTERM while the companion flies the route in OFFBOARD (on the ground there is nothing to hand back).
    wait_until(mock.flying_offboard_over_route, timeout=30, what="the vehicle flying OFFBOARD over the route")
    companion.terminate()
    assert companion.wait(timeout=10) == 0
    assert companion.summary()["outcome"] == "stopped:SIGTERM"
    last_mode = mock.events("mode")[-1]
    assert (last_mode["from"], last_mode["to"], last_mode["source"]) == ("OFFBOARD", "HOLD", "command")
    assert mock.status()["mode"] == "HOLD"
    assert retained_status(mosquitto.url, "sig1")["state"] == "offline"

def taken_over(mock: MockAutopilot) -> bool:
    """The mock has applied the pilot's takeover (it may have waited for the route)."""
    return any(e["fault"] == "pilot_takeover" for e in mock.events("fault"))


def retained_status(url: str, uav_id: str) -> dict[str, Any]:
    """The retained status a ground station would read on connecting."""
    import asyncio
    import json

    import aiomqtt

    from companion.iot.broker import BrokerAddress

    address = BrokerAddress.parse(url)

    async def read() -> dict[str, Any]:
        async with aiomqtt.Client(address.host, address.port, identifier=f"ground-{uav_id}") as client:
            await client.subscribe(f"fastorslow/uav/{uav_id}/status", qos=1)
            async for message in client.messages:
                document: dict[str, Any] = json.loads(bytes(message.payload))  # type: ignore[arg-type]
                return document
        raise AssertionError("no status")

    return asyncio.run(asyncio.wait_for(read(), 5.0))
