"""The companion's durable store of IoT packets: every packet collected, kept before it is acknowledged.

One SQLite file in WAL mode with `synchronous=FULL`: the collector acknowledges a packet to the broker
only after the transaction holding it has committed, and from then on the broker forgets it, so the
commit itself must survive a power cut, not only a crash of the process (`NORMAL` in WAL mode keeps
the last commits only if the OS gets to flush them). The cost is one fsync per commit; the collector
commits whatever has arrived as one batch, so a burst costs one fsync, not one per packet
(bench/packet_store.py measures both).

Packets are unique by (node, seq): the broker may deliver a packet twice (QoS 1 is at-least-once,
and it resends what was not acknowledged before a disconnect), and the second copy is ignored.
A payload that is not a packet of this world (`companion.iot.packet_check`) is kept aside in
`quarantine` with the reason, never dropped silently and never able to stop the collector. The
quarantine is bounded: every refusal is counted by kind (`quarantine_count`), but only the first
`MAX_QUARANTINE_ROWS` are kept, each cut to `MAX_KEPT_BYTES`, so a flood of junk cannot fill the disk.

A packet the store itself refuses (a constraint, a value SQLite cannot hold) is quarantined too, as
kind `store`, with its bytes, and counted as *unstored*: it is acknowledged like the rest, so the
broker does not resend it forever ahead of every packet behind it. Only a store that cannot write
at all (the disk, or the quarantine itself failing) fails the batch, which then is not acknowledged.

The store is synchronous and thread-safe (one connection behind a lock), so asyncio callers run it
in a worker thread (`asyncio.to_thread`) and the event loop never waits for an fsync.
"""

from __future__ import annotations

import sqlite3
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.iot.packet_check import (
    PACKET_SCHEMA,
    TOPIC_PATTERN,
    IotPacket,
    MalformedPacketError,
    PacketRules,
    parse_packet,
)

__all__ = ["PACKET_SCHEMA", "TOPIC_PATTERN", "IotPacket", "MalformedPacketError", "PacketRules",
           "PacketStore", "PacketStoreError", "QuarantinedPayload", "Received", "StoreOutcome",
           "StoredPacket", "parse_packet"]

STORE_VERSION = 1
MAX_QUARANTINE_ROWS = 10_000
MAX_KEPT_BYTES = 2048
_COLUMNS = "id, node, cell, node_index, seq, ts, slot, topic, payload, received_at, forwarded_at"

_TABLES = """
CREATE TABLE IF NOT EXISTS packet (
    id INTEGER PRIMARY KEY,
    node TEXT NOT NULL,
    cell INTEGER NOT NULL,
    node_index INTEGER NOT NULL,
    seq INTEGER NOT NULL,
    ts REAL NOT NULL,            -- the mock's world time when the node sent it
    slot INTEGER NOT NULL,       -- the mock's slot number when the node sent it
    topic TEXT NOT NULL,
    payload BLOB NOT NULL,       -- exactly as received, forwarded verbatim
    received_at REAL NOT NULL,   -- the companion's wall clock (UNIX s)
    forwarded_at REAL,           -- set once the ground broker acknowledged it
    UNIQUE (node, seq)
);
CREATE INDEX IF NOT EXISTS packet_waiting ON packet (id) WHERE forwarded_at IS NULL;
CREATE TABLE IF NOT EXISTS quarantine (
    id INTEGER PRIMARY KEY,
    topic TEXT NOT NULL,
    payload BLOB NOT NULL,
    reason TEXT NOT NULL,
    received_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS quarantine_count (
    kind TEXT PRIMARY KEY,       -- which check refused it (packet_check), or 'store'
    count INTEGER NOT NULL
);
"""


class PacketStoreError(RuntimeError):
    """The store file cannot be used (not a packet store, or of another version)."""


@dataclass(frozen=True)
class StoredPacket:
    """A packet in the store, with the store's id (the order of arrival) and its forwarding mark."""

    id: int
    packet: IotPacket
    received_at: float
    forwarded_at: float | None


@dataclass(frozen=True)
class QuarantinedPayload:
    id: int
    topic: str
    payload: bytes
    reason: str
    received_at: float


@dataclass(frozen=True)
class Received:
    """A message as the collector got it off the wire, before it is known to be a packet."""

    topic: str
    payload: bytes
    received_at: float


@dataclass(frozen=True)
class StoreOutcome:
    """What one batch did: the packets that were new (in order), duplicates, quarantined payloads
    (by kind), and of those the packets the store itself refused (`unstored`: real ones, lost)."""

    new: tuple[IotPacket, ...]
    duplicates: int
    quarantined: int
    kinds: dict[str, int] = field(default_factory=dict)
    unstored: int = 0


class PacketStore:
    """A SQLite file of packets (unique by node and seq) and quarantined payloads."""

    def __init__(self, path: Path | str, *, synchronous: str = "FULL") -> None:
        if synchronous not in ("FULL", "NORMAL", "EXTRA"):
            raise ValueError(f"synchronous must be FULL, NORMAL or EXTRA, got {synchronous!r}")
        self.path = Path(path)
        self._lock = threading.Lock()
        # isolation_level=None: transactions are explicit (BEGIN IMMEDIATE … COMMIT) below.
        self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        try:
            self._open(synchronous)
        except sqlite3.DatabaseError as error:
            self._db.close()
            raise PacketStoreError(f"{self.path}: not a packet store ({error})") from None

    def _open(self, synchronous: str) -> None:
        version = self._db.execute("PRAGMA user_version").fetchone()[0]
        if version not in (0, STORE_VERSION):
            raise PacketStoreError(f"{self.path}: packet store version {version}, this companion reads "
                                   f"version {STORE_VERSION}")
        mode = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
        if mode != "wal":
            raise PacketStoreError(f"{self.path}: SQLite refused WAL mode (got {mode!r})")
        self._db.execute(f"PRAGMA synchronous={synchronous}")
        self._db.executescript(_TABLES)
        self._db.execute(f"PRAGMA user_version={STORE_VERSION}")
        self._quarantine_rows = self._scalar_unlocked("SELECT COUNT(*) FROM quarantine")

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def __enter__(self) -> PacketStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- writing -----------------------------------------------------------------------------------

    def store(self, received: Sequence[Received], rules: PacketRules | None = None) -> StoreOutcome:
        """Keep a batch of received messages in one committed transaction; returns only once on disk.

        Packets are stored (a duplicate of a stored (node, seq) is ignored), anything else is
        quarantined with the reason. Raises sqlite3.Error if the transaction could not commit, in
        which case nothing of the batch is stored and nothing must be acknowledged.
        """
        new: list[IotPacket] = []
        duplicates = unstored = 0
        kinds: dict[str, int] = {}
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                for message in received:
                    try:
                        packet = parse_packet(message.topic, message.payload, rules)
                    except MalformedPacketError as error:
                        self._quarantine(message, error.kind, str(error))
                        kinds[error.kind] = kinds.get(error.kind, 0) + 1
                        continue
                    inserted = self._insert(packet, message)
                    if inserted is None:
                        kinds["store"] = kinds.get("store", 0) + 1
                        unstored += 1
                    elif inserted:
                        new.append(packet)
                    else:
                        duplicates += 1
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                self._quarantine_rows = self._scalar_unlocked("SELECT COUNT(*) FROM quarantine")
                raise
        return StoreOutcome(tuple(new), duplicates, sum(kinds.values()), kinds, unstored)

    def _insert(self, packet: IotPacket, message: Received) -> bool | None:
        """True: stored; False: a copy of a stored packet; None: the store refused this packet (it is
        quarantined). A store that cannot write at all raises (sqlite3.OperationalError, or the
        quarantine failing too), and the caller's batch fails."""
        self._db.execute("SAVEPOINT packet")
        try:
            cursor = self._db.execute(
                "INSERT OR IGNORE INTO packet (node, cell, node_index, seq, ts, slot, topic, payload,"
                " received_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (packet.node, packet.cell, packet.node_index, packet.seq, packet.ts, packet.slot,
                 packet.topic, packet.payload, message.received_at),
            )
        except sqlite3.OperationalError:
            raise
        except (sqlite3.Error, OverflowError, ValueError, TypeError) as error:
            self._db.execute("ROLLBACK TO packet")
            self._db.execute("RELEASE packet")
            self._quarantine(message, "store", f"the store refused the packet ({error})")
            return None
        self._db.execute("RELEASE packet")
        return cursor.rowcount == 1

    def _quarantine(self, message: Received, kind: str, reason: str) -> None:
        self._db.execute("INSERT INTO quarantine_count (kind, count) VALUES (?, 1) "
                         "ON CONFLICT (kind) DO UPDATE SET count = count + 1", (kind,))
        if self._quarantine_rows < MAX_QUARANTINE_ROWS:
            self._db.execute(
                "INSERT INTO quarantine (topic, payload, reason, received_at) VALUES (?, ?, ?, ?)",
                (message.topic[:256], message.payload[:MAX_KEPT_BYTES], reason[:500], message.received_at),
            )
            self._quarantine_rows += 1

    def mark_forwarded(self, ids: Iterable[int], at: float | None = None) -> int:
        """Mark packets as acknowledged by the ground broker; returns how many were newly marked."""
        stamp = time.time() if at is None else at
        rows = [(stamp, packet_id) for packet_id in ids]
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                cursor = self._db.executemany(
                    "UPDATE packet SET forwarded_at = ? WHERE id = ? AND forwarded_at IS NULL", rows
                )
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        return cursor.rowcount

    # --- reading -----------------------------------------------------------------------------------

    def waiting(self, limit: int = 100) -> list[StoredPacket]:
        """The oldest packets not yet forwarded, at most `limit`, in order of arrival."""
        with self._lock:
            rows = self._db.execute(
                f"SELECT {_COLUMNS} FROM packet WHERE forwarded_at IS NULL ORDER BY id LIMIT ?", (limit,)
            ).fetchall()
        return [_stored(row) for row in rows]

    def packets(self) -> Iterator[StoredPacket]:
        """Every stored packet in order of arrival."""
        with self._lock:
            rows = self._db.execute(f"SELECT {_COLUMNS} FROM packet ORDER BY id").fetchall()
        return (_stored(row) for row in rows)

    def quarantined(self) -> list[QuarantinedPayload]:
        with self._lock:
            rows = self._db.execute(
                "SELECT id, topic, payload, reason, received_at FROM quarantine ORDER BY id"
            ).fetchall()
        return [QuarantinedPayload(row[0], row[1], bytes(row[2]), row[3], row[4]) for row in rows]

    def count(self) -> int:
        return self._scalar("SELECT COUNT(*) FROM packet")

    def count_forwarded(self) -> int:
        return self._scalar("SELECT COUNT(*) FROM packet WHERE forwarded_at IS NOT NULL")

    def count_waiting(self) -> int:
        return self._scalar("SELECT COUNT(*) FROM packet WHERE forwarded_at IS NULL")

    def count_quarantined(self) -> int:
        """Every payload ever refused (its row may not have been kept: MAX_QUARANTINE_ROWS)."""
        return max(self._scalar("SELECT COALESCE(SUM(count), 0) FROM quarantine_count"),
                   self._scalar("SELECT COUNT(*) FROM quarantine"))

    def quarantine_counts(self) -> dict[str, int]:
        """Refused payloads by kind (packet_check's kinds, and 'store')."""
        with self._lock:
            rows = self._db.execute("SELECT kind, count FROM quarantine_count ORDER BY kind").fetchall()
        return {str(kind): int(count) for kind, count in rows}

    def _scalar(self, query: str) -> int:
        with self._lock:
            return self._scalar_unlocked(query)

    def _scalar_unlocked(self, query: str) -> int:
        return int(self._db.execute(query).fetchone()[0])


def _stored(row: tuple[Any, ...]) -> StoredPacket:
    (packet_id, node, cell, node_index, seq, ts, slot, topic, payload, received_at, forwarded_at) = row
    packet = IotPacket(node, cell, node_index, seq, ts, slot, topic, bytes(payload))
    return StoredPacket(packet_id, packet, received_at, forwarded_at)
