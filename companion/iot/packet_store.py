"""The companion's durable store of IoT packets: every packet collected, kept before it is acknowledged.

One SQLite file in WAL mode with `synchronous=FULL`: the collector acknowledges a packet to the broker
only after the transaction holding it has committed, and from then on the broker forgets it, so the
commit itself must survive a power cut, not only a crash of the process (`NORMAL` in WAL mode keeps
the last commits only if the OS gets to flush them). The cost is one fsync per commit; the collector
commits whatever has arrived as one batch, so a burst costs one fsync, not one per packet
(bench/packet_store.py measures both).

Packets are unique by (node, seq): the broker may deliver a packet twice (QoS 1 is at-least-once,
and it resends what was not acknowledged before a disconnect), and the second copy is ignored.
A payload that is not a packet of the contract is kept aside in `quarantine` with the reason, never
dropped silently and never able to stop the collector.

The store is synchronous and thread-safe (one connection behind a lock), so asyncio callers run it
in a worker thread (`asyncio.to_thread`) and the event loop never waits for an fsync.
"""

from __future__ import annotations

import json
import math
import re
import sqlite3
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

PACKET_SCHEMA = "fast-or-slow/iot-packet/1"
TOPIC_PATTERN = re.compile(r"fastorslow/iot/(\d+)/(\d+)")
STORE_VERSION = 1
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
"""


class MalformedPacketError(ValueError):
    """A payload that is not an IoT packet of the contract; the message says what is wrong."""


class PacketStoreError(RuntimeError):
    """The store file cannot be used (not a packet store, or of another version)."""


@dataclass(frozen=True)
class IotPacket:
    """One packet as a node sent it (the contract's fields) plus where it came from."""

    node: str
    cell: int
    node_index: int
    seq: int
    ts: float
    slot: int
    topic: str
    payload: bytes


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
    """What one batch did: the packets that were new (in order), duplicates, quarantined payloads."""

    new: tuple[IotPacket, ...]
    duplicates: int
    quarantined: int


def _int_field(document: dict[str, Any], key: str) -> int:
    value = document.get(key)
    # bool is an int in Python; a node sending `true` for a sequence number is malformed.
    if not isinstance(value, int) or isinstance(value, bool):
        raise MalformedPacketError(f"field {key!r} must be an integer, got {value!r}")
    if value < 0:
        raise MalformedPacketError(f"field {key!r} must be ≥ 0, got {value}")
    return value


def parse_packet(topic: str, payload: bytes) -> IotPacket:
    """The packet in `payload` received on `topic`, or MalformedPacketError naming the first thing wrong."""
    match = TOPIC_PATTERN.fullmatch(topic)
    if match is None:
        raise MalformedPacketError(f"topic {topic!r} is not fastorslow/iot/<cell>/<node>")
    try:
        document = json.loads(payload)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise MalformedPacketError(f"payload is not JSON: {error}") from None
    if not isinstance(document, dict):
        raise MalformedPacketError(f"payload is a JSON {type(document).__name__}, not an object")
    if document.get("schema") != PACKET_SCHEMA:
        schema = document.get("schema")
        raise MalformedPacketError(f"field 'schema' must be {PACKET_SCHEMA!r}, got {schema!r}")
    cell = _int_field(document, "cell")
    node_index = _int_field(document, "node_index")
    seq = _int_field(document, "seq")
    slot = _int_field(document, "slot")
    ts = document.get("ts")
    if not isinstance(ts, int | float) or isinstance(ts, bool) or not math.isfinite(ts):
        raise MalformedPacketError(f"field 'ts' must be a finite number, got {ts!r}")
    node = document.get("node")
    if node != f"c{cell}n{node_index}":
        raise MalformedPacketError(f"field 'node' is {node!r}, but cell {cell} and node_index {node_index} "
                              f"make c{cell}n{node_index}")
    if (int(match.group(1)), int(match.group(2))) != (cell, node_index):
        raise MalformedPacketError(f"topic {topic!r} does not match cell {cell}, node_index {node_index}")
    return IotPacket(node, cell, node_index, seq, float(ts), slot, topic, payload)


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

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def __enter__(self) -> PacketStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- writing -----------------------------------------------------------------------------------

    def store(self, received: Sequence[Received]) -> StoreOutcome:
        """Keep a batch of received messages in one committed transaction; returns only once on disk.

        Packets are stored (a duplicate of a stored (node, seq) is ignored), anything else is
        quarantined with the reason. Raises sqlite3.Error if the transaction could not commit, in
        which case nothing of the batch is stored and nothing must be acknowledged.
        """
        new: list[IotPacket] = []
        duplicates = quarantined = 0
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                for message in received:
                    try:
                        packet = parse_packet(message.topic, message.payload)
                    except MalformedPacketError as error:
                        self._db.execute(
                            "INSERT INTO quarantine (topic, payload, reason, received_at)"
                            " VALUES (?, ?, ?, ?)",
                            (message.topic, message.payload, str(error), message.received_at),
                        )
                        quarantined += 1
                        continue
                    cursor = self._db.execute(
                        "INSERT OR IGNORE INTO packet (node, cell, node_index, seq, ts, slot, topic, payload,"
                        " received_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        (packet.node, packet.cell, packet.node_index, packet.seq, packet.ts, packet.slot,
                         packet.topic, packet.payload, message.received_at),
                    )
                    if cursor.rowcount == 1:
                        new.append(packet)
                    else:
                        duplicates += 1
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        return StoreOutcome(tuple(new), duplicates, quarantined)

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
        return self._scalar("SELECT COUNT(*) FROM quarantine")

    def _scalar(self, query: str) -> int:
        with self._lock:
            return int(self._db.execute(query).fetchone()[0])


def _stored(row: tuple[Any, ...]) -> StoredPacket:
    (packet_id, node, cell, node_index, seq, ts, slot, topic, payload, received_at, forwarded_at) = row
    packet = IotPacket(node, cell, node_index, seq, ts, slot, topic, bytes(payload))
    return StoredPacket(packet_id, packet, received_at, forwarded_at)
