"""The embedded engine: one SQLite file, WAL, `synchronous=FULL` (a commit is on disk before the ack)."""

from __future__ import annotations

import sqlite3
from collections.abc import Sequence
from typing import Any

from ground.db.database import Database, DatabaseError
from ground.db.url import DatabaseUrl
from ground.messages import Packet


class SqliteDatabase(Database):
    dialect = "sqlite"

    def __init__(self, url: DatabaseUrl) -> None:
        super().__init__(url)
        assert url.path is not None
        try:
            # isolation_level=None: transactions are explicit (BEGIN IMMEDIATE … COMMIT).
            self._db = sqlite3.connect(url.path, isolation_level=None, check_same_thread=False, timeout=30)
            mode = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
        except sqlite3.Error as error:
            raise DatabaseError(f"{url.url}: cannot open ({error})") from None
        if mode != "wal":
            self._db.close()
            raise DatabaseError(f"{url.url}: SQLite refused WAL mode (got {mode!r})")
        # The broker forgets a message once acked: the commit before the ack must survive a power cut.
        self._db.execute("PRAGMA synchronous=FULL")

    def _execute(self, sql: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        if not self._db.in_transaction and not sql.lstrip().upper().startswith(("BEGIN", "CREATE")):
            self._db.execute("BEGIN")
        return self._db.execute(sql, tuple(params)).fetchall()

    def _begin(self) -> None:
        self._db.execute("BEGIN IMMEDIATE")

    def _commit(self) -> None:
        if self._db.in_transaction:
            self._db.execute("COMMIT")

    def _rollback(self) -> None:
        if self._db.in_transaction:
            self._db.execute("ROLLBACK")

    def _lock_schema(self) -> None:
        pass  # BEGIN IMMEDIATE holds the file's write lock already

    def _table_exists(self, table: str) -> bool:
        rows = self._db.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?", (table,))
        return rows.fetchone() is not None

    def _insert_packets(self, packets: list[Packet], now: float) -> set[tuple[str, str, int]]:
        new: set[tuple[str, str, int]] = set()
        for p in packets:
            cursor = self._db.execute(
                "INSERT OR IGNORE INTO packet (uav, node, cell, node_index, seq, ts, slot, received_at,"
                " forwarded_at, ingested_at, payload) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (p.uav, p.node, p.cell, p.node_index, p.seq, p.ts, p.slot, p.received_at, p.forwarded_at,
                 now, p.payload))
            if cursor.rowcount == 1:
                new.add((p.uav, p.node, p.seq))
        return new

    def _insert_ignoring(self, table: str, columns: Sequence[str], rows: list[tuple[Any, ...]]) -> list[bool]:
        sql = (f"INSERT OR IGNORE INTO {table} ({', '.join(columns)})"
               f" VALUES ({', '.join('?' for _ in columns)})")
        return [self._db.execute(sql, row).rowcount == 1 for row in rows]

    def columns(self, table: str) -> list[str]:
        with self._lock:
            return [row[1] for row in self._db.execute(f"PRAGMA table_info({table})").fetchall()]

    def close(self) -> None:
        with self._lock:
            self._db.close()
