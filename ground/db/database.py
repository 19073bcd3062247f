"""The ground's database: one interface, two engines (SQLite embedded, PostgreSQL for a fleet).

A `Database` is synchronous and holds one connection behind a lock; asyncio callers run it in a
worker thread (`asyncio.to_thread`), so a commit never holds the event loop. `store()` returns only
once the batch is committed: the ingest acknowledges the MQTT messages after that, never before.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from ground.db.schema import MIGRATIONS, SCHEMA_VERSION, VERSION_TABLE
from ground.db.url import DatabaseUrl
from ground.messages import Event, Packet, Quarantined, Record, SlotReport, Status

PACKET_COLUMNS = ("id", "uav", "node", "cell", "node_index", "seq", "ts", "slot", "received_at",
                  "forwarded_at", "ingested_at", "payload")
EXPORT_TABLES = ("packet", "uav_status", "slot_report", "uav_event", "quarantine")


class DatabaseError(RuntimeError):
    """The database cannot be used as the ground's (unreachable, another schema, newer than the tool)."""


@dataclass
class Stored:
    """What one committed batch changed: the records that were new, in order, and what was not."""

    new: list[Record] = field(default_factory=list)
    duplicates: int = 0
    quarantined: int = 0

    @property
    def new_packets(self) -> int:
        return sum(isinstance(record, Packet) for record in self.new)


class Database(ABC):
    dialect: str

    def __init__(self, url: DatabaseUrl) -> None:
        self.url = url
        self._lock = threading.Lock()

    # --- engine-specific ---------------------------------------------------------------------------

    @abstractmethod
    def _execute(self, sql: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        """Run one statement (`?` placeholders) inside the current transaction; rows if any."""

    @abstractmethod
    def _begin(self) -> None: ...

    @abstractmethod
    def _commit(self) -> None: ...

    @abstractmethod
    def _rollback(self) -> None: ...

    @abstractmethod
    def _lock_schema(self) -> None:
        """Keep two ground processes from migrating at once (inside the migration's transaction)."""

    @abstractmethod
    def _insert_packets(self, packets: list[Packet], now: float) -> set[tuple[str, str, int]]:
        """Insert, ignoring (uav, node, seq) already stored; the keys that were new."""

    @abstractmethod
    def _insert_ignoring(self, table: str, columns: Sequence[str], rows: list[tuple[Any, ...]]) -> list[bool]:
        """Insert rows, ignoring those that break a unique key; for each, whether it was new."""

    @abstractmethod
    def _table_exists(self, table: str) -> bool: ...

    @abstractmethod
    def close(self) -> None: ...

    # --- schema ------------------------------------------------------------------------------------

    def schema_version(self) -> int:
        with self._lock:
            return self._version()

    def _version(self) -> int:
        if not self._table_exists("schema_version"):
            return 0
        rows = self._execute("SELECT MAX(version) FROM schema_version")
        self._commit()
        return int(rows[0][0] or 0)

    def migrate(self, target: int = SCHEMA_VERSION) -> list[int]:
        """Apply the migrations this database lacks, up to `target`, each in its own transaction."""
        applied: list[int] = []
        with self._lock:
            for migration in MIGRATIONS:
                if migration.version > target:
                    break
                self._begin()
                try:
                    self._execute(VERSION_TABLE)
                    self._lock_schema()
                    current = int(self._execute("SELECT MAX(version) FROM schema_version")[0][0] or 0)
                    if current > SCHEMA_VERSION:
                        raise DatabaseError(f"{self.url.redacted}: schema version {current} is newer than "
                                            f"this ground tool's ({SCHEMA_VERSION}); upgrade the tool")
                    if current >= migration.version:
                        self._commit()
                        continue
                    for statement in migration.statements(self.dialect):
                        self._execute(statement)
                    self._execute("INSERT INTO schema_version (version, reason, applied_at) VALUES (?, ?, ?)",
                                  (migration.version, migration.reason, time.time()))
                    self._commit()
                except BaseException:
                    self._rollback()
                    raise
                applied.append(migration.version)
        return applied

    def check_schema(self) -> None:
        """DatabaseError unless the schema is this tool's (for readers, which never migrate)."""
        version = self.schema_version()
        if version != SCHEMA_VERSION:
            raise DatabaseError(f"{self.url.redacted}: schema version {version}, this tool reads "
                                f"{SCHEMA_VERSION} (run `ground serve` once to migrate)")

    # --- writing -----------------------------------------------------------------------------------

    def store(self, records: Sequence[Record]) -> Stored:
        """Keep a batch in one committed transaction; returns only once it is committed.

        A packet, status, slot report or event already stored is ignored (counted as a duplicate);
        quarantined messages are kept with their reason. Raises the engine's error if the commit
        failed, in which case nothing of the batch is stored and nothing may be acknowledged.
        """
        now = time.time()
        packets = [r for r in records if isinstance(r, Packet)]
        statuses = [r for r in records if isinstance(r, Status)]
        slots = [r for r in records if isinstance(r, SlotReport)]
        events = [r for r in records if isinstance(r, Event)]
        quarantined = [r for r in records if isinstance(r, Quarantined)]
        outcome = Stored(quarantined=len(quarantined))
        with self._lock:
            self._begin()
            try:
                new_keys = self._insert_packets(packets, now) if packets else set()
                new_status = self._insert_ignoring(
                    "uav_status", ("uav", "state", "ts", "ingested_at"),
                    [(s.uav, s.state, s.ts, now) for s in statuses])
                new_slots = self._insert_ignoring(
                    "slot_report", ("uav", "ts", "slot", "kind", "speed_level", "energy", "cell", "along_m",
                                    "payload", "ingested_at"),
                    [(s.uav, s.ts, s.slot, s.kind, s.speed_level, s.energy, s.cell, s.along_m, s.payload, now)
                     for s in slots])
                new_events = self._insert_ignoring(
                    "uav_event", ("uav", "ts", "kind", "phase", "payload", "ingested_at"),
                    [(e.uav, e.ts, e.kind, e.phase, e.payload, now) for e in events])
                if quarantined:
                    self._insert_ignoring("quarantine", ("topic", "payload", "reason", "ingested_at"),
                                          [(q.topic, q.payload, q.reason, now) for q in quarantined])
                self._commit()
            except BaseException:
                self._rollback()
                raise
        fresh = {
            **{id(s): new for s, new in zip(statuses, new_status, strict=True)},
            **{id(s): new for s, new in zip(slots, new_slots, strict=True)},
            **{id(e): new for e, new in zip(events, new_events, strict=True)},
        }
        for record in records:
            if isinstance(record, Quarantined):
                continue
            if isinstance(record, Packet):
                key = (record.uav, record.node, record.seq)
                new = key in new_keys
                new_keys.discard(key)  # a second copy in the same batch is a duplicate
            else:
                new = fresh[id(record)]
            if new:
                outcome.new.append(record)
            else:
                outcome.duplicates += 1
        return outcome

    # --- reading -----------------------------------------------------------------------------------

    def query(self, sql: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        """Rows of a read-only query (`?` placeholders), in a transaction of its own."""
        with self._lock:
            try:
                rows = self._execute(sql, params)
                self._commit()
            except BaseException:
                self._rollback()
                raise
        return rows

    def packets(self, *, uav: str | None = None, since: int = 0, limit: int = 100) -> list[dict[str, Any]]:
        """Packets with an id above `since` (the page cursor), oldest first, at most `limit`."""
        where = "id > ?" + (" AND uav = ?" if uav is not None else "")
        params: list[Any] = [since] + ([uav] if uav is not None else [])
        rows = self.query(f"SELECT {', '.join(PACKET_COLUMNS)} FROM packet WHERE {where} ORDER BY id LIMIT ?",
                          [*params, limit])
        return [dict(zip(PACKET_COLUMNS, row, strict=True)) for row in rows]

    def packet_count(self, uav: str | None = None) -> int:
        if uav is None:
            return int(self.query("SELECT COUNT(*) FROM packet")[0][0])
        return int(self.query("SELECT COUNT(*) FROM packet WHERE uav = ?", [uav])[0][0])

    def rows(self, table: str, batch: int = 5000) -> Iterator[tuple[list[str], list[tuple[Any, ...]]]]:
        """A whole table, in batches of rows by id (for export): (column names, rows)."""
        if table not in EXPORT_TABLES:
            raise ValueError(f"no table {table!r}")
        columns = self.columns(table)
        last = 0
        while True:
            rows = self.query(f"SELECT {', '.join(columns)} FROM {table} WHERE id > ? ORDER BY id LIMIT ?",
                              [last, batch])
            if not rows:
                return
            yield columns, rows
            last = int(rows[-1][0])

    @abstractmethod
    def columns(self, table: str) -> list[str]:
        """The table's column names, `id` first."""

    def __enter__(self) -> Database:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_database(url: DatabaseUrl | str) -> Database:
    """A connection to the database at `url` (DatabaseError if it cannot be reached); not migrated."""
    parsed = DatabaseUrl.parse(url) if isinstance(url, str) else url
    if parsed.dialect == "sqlite":
        from ground.db.sqlite import SqliteDatabase

        return SqliteDatabase(parsed)
    from ground.db.postgres import PostgresDatabase

    return PostgresDatabase(parsed)
