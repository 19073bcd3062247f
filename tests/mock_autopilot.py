"""The mock autopilot (`python -m sitl_mock`) as a subprocess for tests, with its control channel.

Used through the `mock_autopilot_factory` fixture in tests/conftest.py: a test picks a free UDP
port, listens there (MAVSDK `udpin://0.0.0.0:PORT` or pymavlink `udpin:127.0.0.1:PORT`), and
starts the mock with `connect=f"udpout://127.0.0.1:{PORT}"`.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


class MockAutopilot:
    """One `sitl_mock` process; `truth()` reads its ground-truth log, `control()` talks to it."""

    def __init__(self, directory: Path, *, scenario: str = "tiny", connect: str | list[str],
                 speedup: float = 1.0, seed: int = 0, mqtt: str | None = None,
                 faults: list[str] | None = None, extra: list[str] | None = None) -> None:
        self.directory = directory
        self.log_path = directory / "truth.jsonl"
        self.stderr_path = directory / "mock.stderr"
        self.stdout_path = directory / "mock.stdout"
        self.scenario = scenario
        # The mock binds its control channel to a port of the kernel's choosing and logs it: a port
        # probed here could be handed out again, to the next probe (the companion's MAVLink port).
        self.control_port = 0
        links = [connect] if isinstance(connect, str) else connect
        self.args = [sys.executable, "-m", "sitl_mock", "--scenario", scenario, "--speedup", str(speedup),
                     "--seed", str(seed), "--log", str(self.log_path),
                     "--control-port", str(self.control_port)]
        for link in links:
            self.args += ["--connect", link]
        if mqtt:
            self.args += ["--mqtt", mqtt]
        for fault in faults or []:
            self.args += ["--fault", fault]
        self.args += extra or []
        self.process: subprocess.Popen[bytes] | None = None
        self.returncode: int | None = None

    def start(self, timeout: float = 15.0) -> MockAutopilot:
        with self.stderr_path.open("wb") as err, self.stdout_path.open("wb") as out:
            self.process = subprocess.Popen(self.args, stdout=out, stderr=err)
        deadline = time.monotonic() + timeout
        while "ready:" not in self.stderr():
            if self.process.poll() is not None:
                raise RuntimeError(f"sitl_mock exited with {self.process.returncode}:\n{self.stderr()}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"sitl_mock not ready within {timeout} s:\n{self.stderr()}")
            time.sleep(0.05)
        while not (start := self.truth("start")):
            if time.monotonic() > deadline:
                raise RuntimeError(f"sitl_mock logged no start record within {timeout} s:\n{self.stderr()}")
            time.sleep(0.05)
        self.control_port = int(start[0]["control_port"])
        return self

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace") if self.stderr_path.exists() else ""

    def control(self, request: dict[str, Any], timeout: float = 5.0) -> dict[str, Any]:
        """Send one control request (a fault or a query) and return the mock's JSON reply."""
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(timeout)
            s.sendto(json.dumps(request).encode(), ("127.0.0.1", self.control_port))
            data, _ = s.recvfrom(65536)
        reply: dict[str, Any] = json.loads(data)
        return reply

    def status(self) -> dict[str, Any]:
        return self.control({"query": "status"})

    def flying_offboard_over_route(self) -> bool:
        """The true vehicle flies OFFBOARD, armed, at the route's altitude and over the route (within
        the mock's `over_route_m`), now: a companion flying its slots, not landing, charging or taking
        off. The mock judges it (`Autopilot.holds`, the condition a fault's `"when"` waits for)."""
        return bool(self.status()["offboard_over_route"])

    def truth(self, kind: str | None = None) -> list[dict[str, Any]]:
        """Records of the ground-truth log so far (complete lines only), of one kind if given."""
        if not self.log_path.exists():
            return []
        records = []
        for line in self.log_path.read_text().splitlines():
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line being written
            if kind is None or record.get("kind") == kind:
                records.append(record)
        return records

    def events(self, name: str | None = None) -> list[dict[str, Any]]:
        return [r for r in self.truth("event") if name is None or r["event"] == name]

    def stop(self, timeout: float = 10.0) -> dict[str, Any] | None:
        """SIGTERM and wait; the summary the mock printed, None if it printed none."""
        if self.process is None:
            return None
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.returncode = self.process.returncode
        self.process = None
        for line in self.stdout_path.read_text().splitlines():
            if line.startswith('{"summary"'):
                summary: dict[str, Any] = json.loads(line)["summary"]
                return summary
        return None
