"""The ground's schema, as a short list of versioned migrations applied by the tool itself.

Why not Alembic: the schema is six tables written in plain SQL for two dialects, and the only user
of it is this package; Alembic would bring SQLAlchemy (a second database layer beside psycopg and
sqlite3) to run a handful of statements. The rule instead: each migration has a number, a one-line
reason and its statements per dialect; `schema_version` records which were applied and when; a
database newer than the tool is refused rather than written to. Migrations are only ever appended.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Migration:
    version: int
    reason: str
    sqlite: tuple[str, ...]
    postgresql: tuple[str, ...]

    def statements(self, dialect: str) -> tuple[str, ...]:
        return self.sqlite if dialect == "sqlite" else self.postgresql


def _tables(key: str, blob: str) -> tuple[str, ...]:
    return (
        f"""CREATE TABLE packet (
            id {key},
            uav TEXT NOT NULL,
            node TEXT NOT NULL,
            cell INTEGER NOT NULL,
            node_index INTEGER NOT NULL,
            seq BIGINT NOT NULL,
            ts DOUBLE PRECISION NOT NULL,
            slot INTEGER NOT NULL,
            received_at DOUBLE PRECISION,
            forwarded_at DOUBLE PRECISION NOT NULL,
            ingested_at DOUBLE PRECISION NOT NULL,
            payload TEXT NOT NULL,
            UNIQUE (uav, node, seq))""",
        f"""CREATE TABLE uav_status (
            id {key},
            uav TEXT NOT NULL,
            state TEXT NOT NULL,
            ts DOUBLE PRECISION NOT NULL,
            ingested_at DOUBLE PRECISION NOT NULL,
            UNIQUE (uav, ts, state))""",
        f"""CREATE TABLE slot_report (
            id {key},
            uav TEXT NOT NULL,
            ts DOUBLE PRECISION NOT NULL,
            slot INTEGER NOT NULL,
            kind TEXT NOT NULL,
            speed_level INTEGER,
            energy INTEGER,
            cell INTEGER,
            along_m DOUBLE PRECISION,
            payload TEXT NOT NULL,
            ingested_at DOUBLE PRECISION NOT NULL,
            UNIQUE (uav, slot, ts))""",
        f"""CREATE TABLE uav_event (
            id {key},
            uav TEXT NOT NULL,
            ts DOUBLE PRECISION NOT NULL,
            kind TEXT NOT NULL,
            phase TEXT,
            payload TEXT NOT NULL,
            ingested_at DOUBLE PRECISION NOT NULL,
            UNIQUE (uav, ts, kind))""",
        f"""CREATE TABLE quarantine (
            id {key},
            topic TEXT NOT NULL,
            payload {blob} NOT NULL,
            reason TEXT NOT NULL,
            ingested_at DOUBLE PRECISION NOT NULL)""",
    )


# Only what a query uses: every index on `packet` costs each insert (bench/ground.py).
_INDEXES = (
    "CREATE INDEX packet_uav_id ON packet (uav, id)",
    "CREATE INDEX slot_report_uav ON slot_report (uav, id)",
)

MIGRATIONS: tuple[Migration, ...] = (
    Migration(1, "packets, statuses, slot reports, events and quarantined messages",
              _tables("INTEGER PRIMARY KEY", "BLOB"),
              _tables("BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY", "BYTEA")),
    Migration(2, "indexes for paging one UAV's packets and slot reports",
              _INDEXES, _INDEXES),
)
SCHEMA_VERSION = MIGRATIONS[-1].version

VERSION_TABLE = """CREATE TABLE IF NOT EXISTS schema_version (
    version INTEGER PRIMARY KEY,
    reason TEXT NOT NULL,
    applied_at DOUBLE PRECISION NOT NULL)"""
