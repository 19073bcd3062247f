"""The estimates' place in the companion's store, so that a restart goes on learning.

A table `estimate` in the packet store's SQLite file (its own connection; the file is in WAL mode,
so it never waits for the collector's commits for long), one row per prior scenario name holding
the estimator's sufficient statistics as JSON (`policies.estimate.FlightEstimator.state`).
Synchronous: call it from a worker thread.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any

_TABLE = """
CREATE TABLE IF NOT EXISTS estimate (
    scenario TEXT PRIMARY KEY,
    state TEXT NOT NULL,        -- FlightEstimator.state() as JSON
    saved_at REAL NOT NULL      -- the companion's wall clock (UNIX s)
)
"""


class EstimateStore:
    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False, timeout=10.0)
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute(_TABLE)

    def load(self, scenario: str) -> dict[str, Any] | None:
        with self._lock:
            row = self._db.execute("SELECT state FROM estimate WHERE scenario = ?", (scenario,)).fetchone()
        if row is None:
            return None
        try:
            state = json.loads(row[0])
        except json.JSONDecodeError:
            return None
        return state if isinstance(state, dict) else None

    def save(self, scenario: str, state: dict[str, Any]) -> None:
        text = json.dumps(state, separators=(",", ":"))
        with self._lock:
            self._db.execute("INSERT INTO estimate (scenario, state, saved_at) VALUES (?, ?, ?) "
                             "ON CONFLICT(scenario) DO UPDATE SET state = excluded.state, "
                             "saved_at = excluded.saved_at", (scenario, text, time.time()))

    def close(self) -> None:
        with self._lock:
            self._db.close()
