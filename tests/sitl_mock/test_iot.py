"""IoT packets reach a real mosquitto broker at the rate the scenario implies."""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Callable
from typing import Any

import paho.mqtt.client as paho
import pytest
from mock_autopilot import MockAutopilot
from mock_clients import GroundStation
from mqtt_broker import MosquittoBroker
from pymavlink import mavutil
from test_ground_station import OFFBOARD, start_mock, take_off

from companion.ports import free_port
from policies.world.scenario import load

pytestmark = pytest.mark.slow  # real processes and a flight: seconds each
M = mavutil.mavlink
PAPER = load("paper")
# On the route's third leg, (60, 60) → (0, 60): along-track 150 m, cell 2 (the dense one).
HOVER = (30.0, 60.0, -PAPER.flight.altitude_m)


class Subscriber:
    """A paho-mqtt client on its own thread, keeping every IoT packet it receives."""

    def __init__(self, broker: MosquittoBroker) -> None:
        self.packets: list[tuple[str, dict[str, Any]]] = []
        self.lock = threading.Lock()
        self.subscribed = threading.Event()
        self.client = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id="iot-test")
        self.client.on_connect = lambda c, *_: c.subscribe("fastorslow/iot/#", qos=1)
        self.client.on_subscribe = lambda *_: self.subscribed.set()
        self.client.on_message = self._on_message
        self.client.connect(broker.host, broker.port)
        self.client.loop_start()
        assert self.subscribed.wait(5)

    def _on_message(self, client: Any, userdata: Any, msg: Any) -> None:
        with self.lock:
            self.packets.append((msg.topic, json.loads(msg.payload)))

    def close(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()


def fly_to_dense_cell_and_hover(gcs: GroundStation, hover_wall_s: float) -> None:
    take_off(gcs)

    def hover() -> None:
        gcs.position_setpoint(*HOVER)

    gcs.pump(0.3, send=hover)
    gcs.conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, OFFBOARD, 0, 0, 0, 0, 0)
    gcs.pump(hover_wall_s, send=hover)


def test_packets_arrive_at_the_scenario_rate(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation,
        mosquitto: MosquittoBroker) -> None:
    subscriber = Subscriber(mosquitto)
    try:
        mock = start_mock(mock_autopilot_factory, ground_station, scenario="paper", seed=7,
                          mqtt=mosquitto.url, speedup=8.0)
        fly_to_dense_cell_and_hover(ground_station, hover_wall_s=6.0)
        assert ground_station.set_mode(4, 3) == M.MAV_RESULT_ACCEPTED  # HOLD over the same spot
        summary = mock.stop()
        assert summary is not None
        ground_station.pump(0.5)
        with subscriber.lock:
            packets = list(subscriber.packets)
    finally:
        subscriber.close()

    slots = [s for s in mock.truth("slot") if s["over_route"]]
    assert len(slots) >= 25 and {s["cell"] for s in slots} >= {2}
    # Everything drawn reached the broker, once, and the mock counted it.
    drawn = sum(s["packets_slot"] for s in slots)
    assert summary["packets_published"] == summary["packets_drawn"] == drawn == len(packets)
    assert summary["packets_unpublished"] == 0
    # The rate: d ~ Binomial(K_c, p_c) per slot in cell c; total within 4 standard deviations.
    mean = sum(PAPER.iot.nodes_per_cell[s["cell"]] * PAPER.iot.p[s["cell"]] for s in slots)
    var = sum(PAPER.iot.nodes_per_cell[s["cell"]] * PAPER.iot.p[s["cell"]] * (1 - PAPER.iot.p[s["cell"]])
              for s in slots)
    assert abs(len(packets) - mean) <= 4 * math.sqrt(var), (len(packets), mean, var)
    # The contract's topic and payload; per-node sequence numbers from 0 without gaps; slots agree.
    per_slot = {s["slot"]: s for s in slots}
    seqs: dict[str, list[int]] = {}
    for topic, p in packets:
        assert p["schema"] == "fast-or-slow/iot-packet/1"
        assert topic == f"fastorslow/iot/{p['cell']}/{p['node_index']}"
        assert p["node"] == f"c{p['cell']}n{p['node_index']}"
        assert 0 <= p["node_index"] < PAPER.iot.nodes_per_cell[p["cell"]]
        assert per_slot[p["slot"]]["cell"] == p["cell"]
        assert p["slot"] * PAPER.uav.slot_s <= p["ts"] < (p["slot"] + 1) * PAPER.uav.slot_s
        seqs.setdefault(p["node"], []).append(p["seq"])
    for node, seq in seqs.items():
        assert sorted(seq) == list(range(len(seq))), node
    for slot, record in per_slot.items():
        assert sum(p["slot"] == slot for _, p in packets) == record["packets_slot"]


def test_a_broker_that_is_down_does_not_stop_the_mock(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation) -> None:
    nobody = f"mqtt://127.0.0.1:{free_port('tcp')}"
    mock = start_mock(mock_autopilot_factory, ground_station, scenario="paper", mqtt=nobody, speedup=8.0)
    fly_to_dense_cell_and_hover(ground_station, hover_wall_s=2.0)
    status = mock.status()
    assert status["mode"] == "OFFBOARD" and status["packets_drawn"] > 0
    summary = mock.stop()
    assert summary is not None and mock.returncode == 0
    assert summary["packets_published"] == 0
    assert summary["packets_unpublished"] == summary["packets_drawn"] > 0
    assert "unreachable" in mock.stderr()


def test_iot_stop_fault_silences_the_nodes(mock_autopilot_factory: Callable[..., MockAutopilot],
                                           ground_station: GroundStation, mosquitto: MosquittoBroker) -> None:
    mock = start_mock(mock_autopilot_factory, ground_station, scenario="paper", mqtt=mosquitto.url,
                      speedup=8.0)
    fly_to_dense_cell_and_hover(ground_station, hover_wall_s=2.0)
    assert mock.control({"fault": "iot_stop"})["ok"]
    before = mock.status()
    ground_station.pump(1.0, send=lambda: ground_station.position_setpoint(*HOVER))
    after = mock.status()
    assert after["packets_drawn"] == before["packets_drawn"]
    assert after["packets_suppressed"] > 0
    stopped_at = mock.events("fault")[0]["t"]
    late = [s for s in mock.truth("slot") if s["t"] > stopped_at]
    assert late and all(s["packets_slot"] == 0 for s in late) and all(s["over_route"] for s in late)
