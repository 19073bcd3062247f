"""MAVProxy, a ground station a new user tries first, drives the mock as it would drive a PX4.

MAVProxy runs as its own process on a console fed through a pipe; the test waits for the lines it
prints (states), never for times. MAVProxy's `mode NAME` cannot set PX4 modes (it hands
pymavlink's (base, main, sub) tuple on as one float and fails, against a real PX4 too), so modes are
set with `long DO_SET_MODE 1 MAIN SUB`, as a user would.
"""

from __future__ import annotations

import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from mock_autopilot import MockAutopilot

from companion.ports import free_port
from sitl_mock.params import px4_parameters

pytestmark = pytest.mark.slow  # two real processes: seconds


class MavProxy:
    """mavproxy.py on a pipe: `send` a console line, `expect` a line matching a pattern."""

    def __init__(self, port: int, directory: Path) -> None:
        exe = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
        assert exe, "MAVProxy is a test dependency (pyproject.toml [dev]); run scripts/setup"
        self.process = subprocess.Popen(
            [sys.executable, exe, f"--master=udpin:127.0.0.1:{port}", "--source-system=250",
             f"--state-basedir={directory}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.put(line.rstrip("\n"))

    def send(self, command: str) -> None:
        assert self.process.stdin is not None
        self.process.stdin.write(command + "\n")
        self.process.stdin.flush()

    def expect(self, pattern: str, timeout: float = 20.0) -> re.Match[str]:
        deadline = time.monotonic() + timeout
        regex = re.compile(pattern)
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.seen.append(line)
            found = regex.search(line)
            if found:
                return found
        printed = "\n".join(self.seen[-40:])
        raise AssertionError(f"MAVProxy never printed /{pattern}/; it printed:\n{printed}")

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


@pytest.fixture
def mavproxy_and_mock(mock_autopilot_factory: Callable[..., MockAutopilot],
                      tmp_path: Path) -> Iterator[tuple[MavProxy, MockAutopilot]]:
    port = free_port()
    proxy = MavProxy(port, tmp_path)
    try:
        mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="paper", speedup=4.0,
                                      extra=["--mode-after-disarm", "px4", "--local-origin", "boot"])
        yield proxy, mock
    finally:
        proxy.close()


def test_mavproxy_parameters_mission_modes_and_a_flight(
        mavproxy_and_mock: tuple[MavProxy, MockAutopilot]) -> None:
    proxy, mock = mavproxy_and_mock
    proxy.expect("online system 1")
    count = len(px4_parameters(5000.0, 12.0).order)
    proxy.expect(f"Received {count} parameters", timeout=30)  # FTP is refused: the parameter list
    proxy.send("param show NAV_RCL_ACT")
    proxy.expect(r"NAV_RCL_ACT\s+2\b")
    proxy.send("param set MIS_TAKEOFF_ALT 4")
    proxy.expect(r"AP: Param MIS_TAKEOFF_ALT = 4")
    proxy.send("wp list")
    proxy.expect("Requesting 0 waypoints")
    # Disarmed, a mode change is always taken: TAKEOFF first, then arming starts the climb.
    proxy.send("long DO_SET_MODE 1 4 2")
    proxy.expect("COMMAND_ACK: DO_SET_MODE: ACCEPTED")
    proxy.send("arm throttle")
    proxy.expect("COMPONENT_ARM_DISARM: ACCEPTED")
    proxy.expect(r"AP: Mode TAKEOFF -> HOLD \(takeoff complete\)", timeout=30)
    assert mock.status()["down"] == pytest.approx(-4.0, abs=0.35)  # MIS_TAKEOFF_ALT as MAVProxy set it
    proxy.send("long NAV_LAND")
    proxy.expect(r"AP: Disarmed by auto disarm \(landed\)", timeout=60)
    proxy.expect(r"AP: Mode LAND -> HOLD \(disarmed\)")  # UserModeIntention::onDisarm
    assert mock.running
