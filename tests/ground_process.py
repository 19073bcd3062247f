"""`ground serve` as a real process for tests, and what the companions publish, as they publish it."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


class GroundProcess:
    """One `python -m ground serve` (at a time); `start()` waits for its dashboard URL."""

    def __init__(self, directory: Path, mqtt: str, db: str, *, extra: list[str] | None = None) -> None:
        self.directory = directory
        self.args = [sys.executable, "-m", "ground", "serve", "--mqtt", mqtt, "--db", db,
                     "--http", "127.0.0.1:0", *(extra or [])]
        self.process: subprocess.Popen[bytes] | None = None
        self.url = ""
        self.starts = 0

    def start(self, timeout: float = 30.0) -> GroundProcess:
        self.starts += 1
        self.stdout = self.directory / f"ground-{self.starts}.stdout"
        self.stderr_path = self.directory / f"ground-{self.starts}.stderr"
        with self.stdout.open("wb") as out, self.stderr_path.open("wb") as err:
            self.process = subprocess.Popen(self.args, stdout=out, stderr=err)
        deadline = time.monotonic() + timeout
        while "subscribed to" not in self.stderr():
            if self.process.poll() is not None:
                raise RuntimeError(f"ground exited with {self.process.returncode}:\n{self.stderr()}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"ground not subscribed within {timeout} s:\n{self.stderr()}")
            time.sleep(0.05)
        line = self.stdout.read_text()
        self.url = line.split("dashboard at ", 1)[1].split()[0].rstrip("/")
        return self

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace") if self.stderr_path.exists() else ""

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def kill(self) -> None:
        """SIGKILL: no clean shutdown, whatever was being committed or acked is cut."""
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait(10)

    def stop(self) -> int | None:
        if self.process is None:
            return None
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode


def data_message(uav: str, cell: int, node_index: int, seq: int, slot: int, ts: float = 0.0
                 ) -> tuple[str, bytes]:
    """A packet as the companion's forwarder sends it (`fastorslow/uav/<uav>/data`)."""
    packet = {"schema": "fast-or-slow/iot-packet/1", "node": f"c{cell}n{node_index}", "cell": cell,
              "node_index": node_index, "seq": seq, "ts": float(slot), "slot": slot}
    return (f"fastorslow/uav/{uav}/data",
            json.dumps({"schema": "fast-or-slow/uav-data/1", "uav_id": uav, "ts": ts or time.time(),
                        "received_at": time.time(), "packet": packet}).encode())


def slot_message(uav: str, slot: int, kind: str = "route", **fields: Any) -> tuple[str, bytes]:
    return (f"fastorslow/uav/{uav}/slot",
            json.dumps({"schema": "fast-or-slow/uav-slot/1", "uav_id": uav, "ts": time.time(), "slot": slot,
                        "kind": kind, **fields}).encode())


def event_message(uav: str, kind: str, **fields: Any) -> tuple[str, bytes]:
    return (f"fastorslow/uav/{uav}/event",
            json.dumps({"schema": "fast-or-slow/uav-event/1", "uav_id": uav, "ts": time.time(), "kind": kind,
                        **fields}).encode())


def status_message(uav: str, state: str) -> tuple[str, bytes]:
    return (f"fastorslow/uav/{uav}/status",
            json.dumps({"schema": "fast-or-slow/uav-status/1", "uav_id": uav, "ts": time.time(),
                        "state": state}).encode())


# What a ground station's mosquitto needs (docs/ground.md): a deep queue for the ground's persistent
# session while it is away (the default, 1000 messages, would drop the rest), and a wide in-flight
# window, since the ground acks only after each commit.
GROUND_BROKER = ["max_queued_messages 1000000", "max_inflight_messages 10000"]


def publish(port: int, messages: list[tuple[str, bytes]], *, qos: int = 1, client_id: str = "") -> None:
    """Publish and wait until the broker acknowledged every message (QoS 1), as a forwarder does."""
    import paho.mqtt.client as mqtt

    client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=client_id, protocol=mqtt.MQTTv311)
    client.max_inflight_messages_set(200)
    client.max_queued_messages_set(0)
    client.connect("127.0.0.1", port)
    client.loop_start()
    try:
        infos = [client.publish(topic, payload, qos=qos) for topic, payload in messages]
        for info in infos:
            info.wait_for_publish(60)
            assert info.is_published(), "the broker did not acknowledge a publish"
    finally:
        client.disconnect()
        client.loop_stop()


def wait_until(condition: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)
