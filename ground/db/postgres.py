"""PostgreSQL through psycopg 3: a batch of packets is a binary `COPY` into a staging table, then one
`INSERT … SELECT … ON CONFLICT DO NOTHING` into `packet`.

The staging table is the connection's own (`TEMPORARY`: not WAL-logged, invisible to other
sessions, emptied at every commit), so COPY, the fastest way in, cannot break the unique key: the
deduplication by (uav, node, seq) is the `INSERT`'s, which also skips a second copy inside the batch.
Both happen in the batch's one transaction, whose commit is durable (`synchronous_commit` as the
server has it, `on` by default: the WAL is flushed before COMMIT returns) before the ingest acks.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import psycopg

from ground.db.database import Database, DatabaseError
from ground.db.url import DatabaseUrl
from ground.messages import Packet

# Any constant will do: it names the ground's migration lock among the server's advisory locks.
MIGRATION_LOCK = 0x6F_72_5F_73  # "or_s"

_STAGE_COLUMNS = ("uav", "node", "cell", "node_index", "seq", "ts", "slot", "received_at", "forwarded_at",
                  "payload")
_STAGE_TYPES = ("text", "text", "int4", "int4", "int8", "float8", "int4", "float8", "float8", "text")
_CREATE_STAGE = f"""
CREATE TEMPORARY TABLE packet_stage ({", ".join(f"{c} {t}" for c, t in zip(_STAGE_COLUMNS, _STAGE_TYPES,
                                                                          strict=True))})
ON COMMIT DELETE ROWS
"""
_COPY_STAGE = f"COPY packet_stage ({', '.join(_STAGE_COLUMNS)}) FROM STDIN (FORMAT BINARY)"
_INSERT_PACKETS = f"""
INSERT INTO packet ({', '.join(_STAGE_COLUMNS)}, ingested_at)
SELECT {', '.join(_STAGE_COLUMNS)}, %s FROM packet_stage
ON CONFLICT (uav, node, seq) DO NOTHING
RETURNING uav, node, seq
"""


class PostgresDatabase(Database):
    dialect = "postgresql"

    def __init__(self, url: DatabaseUrl, *, connect_timeout_s: float = 10.0) -> None:
        super().__init__(url)
        try:
            self._db = psycopg.connect(url.url, connect_timeout=int(connect_timeout_s),
                                       application_name="fastorslow-ground")
        except psycopg.Error as error:
            reason = " ".join(str(error).split())  # one line (libpq puts hints on lines of their own)
            raise DatabaseError(f"{url.redacted}: cannot connect ({reason})") from None
        self._db.execute(_CREATE_STAGE)  # this connection's, for as long as it lives
        self._db.commit()

    def _execute(self, sql: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        cursor = self._db.execute(sql.replace("?", "%s"), tuple(params) or None)
        return cursor.fetchall() if cursor.description is not None else []

    def _begin(self) -> None:
        pass  # psycopg opens a transaction on the first statement (autocommit off)

    def _commit(self) -> None:
        self._db.commit()

    def _rollback(self) -> None:
        if not self._db.closed:
            self._db.rollback()

    def _lock_schema(self) -> None:
        self._db.execute("SELECT pg_advisory_xact_lock(%s)", (MIGRATION_LOCK,))

    def _table_exists(self, table: str) -> bool:
        rows = self._db.execute("SELECT to_regclass(%s) IS NOT NULL", (table,)).fetchall()
        return bool(rows[0][0])

    def _insert_packets(self, packets: list[Packet], now: float) -> set[tuple[str, str, int]]:
        with self._db.cursor() as cursor:
            with cursor.copy(_COPY_STAGE) as copy:
                copy.set_types(_STAGE_TYPES)
                for p in packets:
                    copy.write_row((p.uav, p.node, p.cell, p.node_index, p.seq, p.ts, p.slot, p.received_at,
                                    p.forwarded_at, p.payload))
            rows = cursor.execute(_INSERT_PACKETS, (now,)).fetchall()
        return {(row[0], row[1], int(row[2])) for row in rows}

    def _insert_ignoring(self, table: str, columns: Sequence[str], rows: list[tuple[Any, ...]]) -> list[bool]:
        sql = (f"INSERT INTO {table} ({', '.join(columns)}) VALUES ({', '.join('%s' for _ in columns)})"
               " ON CONFLICT DO NOTHING RETURNING 1")
        new = []
        with self._db.cursor() as cursor:
            for row in rows:
                cursor.execute(sql, row)
                new.append(cursor.fetchone() is not None)
        return new

    def columns(self, table: str) -> list[str]:
        rows = self.query("SELECT column_name FROM information_schema.columns WHERE table_name = ?"
                          " ORDER BY ordinal_position", [table])
        return [row[0] for row in rows]

    def close(self) -> None:
        with self._lock:
            self._db.close()
