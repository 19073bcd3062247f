"""`ground export`: a table of the ground database as CSV or Parquet (pyarrow), read in batches."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from ground.db.database import Database

INTEGER_COLUMNS = {"id", "cell", "node_index", "seq", "slot", "speed_level", "energy"}
FLOAT_COLUMNS = {"ts", "received_at", "forwarded_at", "ingested_at", "along_m"}
BINARY_COLUMNS = {"payload@quarantine"}
FORMATS = ("csv", "parquet")


def export(database: Database, table: str, fmt: str, out: Path) -> int:
    """Write `table` to `out`; returns the number of rows written."""
    if fmt == "csv":
        return _csv(database, table, out)
    return _parquet(database, table, out)


def _csv(database: Database, table: str, out: Path) -> int:
    written = 0
    with out.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(database.columns(table))
        for _, rows in database.rows(table):
            # Raw quarantined payloads are bytes: hex keeps the CSV one line per row.
            writer.writerows([[v.hex() if isinstance(v, bytes | memoryview) and not isinstance(v, str)
                               else v for v in row] for row in rows])
            written += len(rows)
    return written


def _parquet(database: Database, table: str, out: Path) -> int:
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = database.columns(table)

    def kind(column: str) -> Any:
        if column in INTEGER_COLUMNS:
            return pa.int64()
        if column in FLOAT_COLUMNS:
            return pa.float64()
        if f"{column}@{table}" in BINARY_COLUMNS:
            return pa.binary()
        return pa.string()

    schema = pa.schema([(column, kind(column)) for column in columns])
    written = 0
    with pq.ParquetWriter(out, schema) as writer:
        for _, rows in database.rows(table):
            data = {column: [bytes(r[i]) if isinstance(r[i], memoryview) else r[i] for r in rows]
                    for i, column in enumerate(columns)}
            writer.write_table(pa.table(data, schema=schema))
            written += len(rows)
    return written
