"""The companion as a real process (`python -m companion fly`), for end-to-end tests."""

from __future__ import annotations

import json
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


class CompanionProcess:
    def __init__(self, directory: Path, port: int, policy: Path | None, *, scenario: str = "tiny",
                 mqtt: str | None = None, extra: list[str] | None = None, store: Path | None = None) -> None:
        """`policy` None: none given (`--adapt` flies its own); `store`: another flight's, to go on from."""
        self.slot_log = directory / "slots.jsonl"
        self.store = store or directory / "packets.sqlite"
        self.stdout_path = directory / "companion.stdout"
        self.stderr_path = directory / "companion.stderr"
        self.args = [sys.executable, "-m", "companion", "fly", "--connect", f"udpin://0.0.0.0:{port}",
                     "--scenario", scenario, *(["--policy", str(policy)] if policy is not None else []),
                     "--slot-log", str(self.slot_log), "--store", str(self.store), "--json", *(extra or [])]
        if mqtt is not None:
            self.args += ["--mqtt", mqtt]
        with self.stdout_path.open("wb") as out, self.stderr_path.open("wb") as err:
            self.process = subprocess.Popen(self.args, stdout=out, stderr=err)

    def slots(self) -> list[dict[str, Any]]:
        if not self.slot_log.exists():
            return []
        records = []
        for line in self.slot_log.read_text().splitlines():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # being written
        return records

    def route_slots(self) -> list[dict[str, Any]]:
        return [r for r in self.slots() if r["kind"] == "route"]

    def stored_packets(self) -> int:
        """Packets in the companion's store now (read beside the running companion)."""
        if not self.store.exists():
            return 0
        with sqlite3.connect(self.store) as db:
            return int(db.execute("SELECT COUNT(*) FROM packet").fetchone()[0])

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def wait(self, timeout: float) -> int:
        try:
            return self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            tail = self.stderr()[-3000:]
            raise AssertionError(f"companion still running after {timeout} s:\n{tail}") from None

    def terminate(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)

    def summary(self) -> dict[str, Any]:
        """The summary JSON object the companion printed as its last line."""
        lines = self.stdout_path.read_text().strip().splitlines()
        assert lines, f"the companion printed nothing:\n{self.stderr()[-3000:]}"
        document: dict[str, Any] = json.loads(lines[-1])
        return document


def wait_until(condition: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)
