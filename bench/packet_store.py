"""Packet store throughput: packets kept per second, one commit per packet and one per batch.

    .venv/bin/python bench/packet_store.py [--runs 5] [--packets 2000] [--dir DIR]

Each run writes fresh packets into a fresh store (SQLite, WAL) on the disk under DIR (by default a
temporary directory on the filesystem of the repository's out/, not a tmpfs, since fsync is the
cost being measured) and prints the median over the runs. `synchronous=FULL` is what the companion
uses (see companion/packet_store.py); NORMAL is shown for the price of that choice. The collector
commits one batch per burst of arrivals, so the batched rows are the collector's ceiling under load
and the one-per-packet rows its rate when packets trickle in one at a time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from companion.iot.packet_store import PacketStore, Received


def packets(count: int, start: int) -> list[Received]:
    """Packets as the mock sends them: 16 nodes in each of 4 cells, seq counting per node."""
    messages = []
    for i in range(start, start + count):
        cell, node, seq = (i // 16) % 4, i % 16, i // 64
        payload = json.dumps({"schema": "fast-or-slow/iot-packet/1", "node": f"c{cell}n{node}", "cell": cell,
                              "node_index": node, "seq": seq, "ts": seq * 1.0, "slot": seq},
                             separators=(",", ":")).encode()
        messages.append(Received(f"fastorslow/iot/{cell}/{node}", payload, time.time()))
    return messages


def one_run(directory: Path, synchronous: str, total: int, batch: int) -> float:
    """Packets per second for `total` packets committed `batch` at a time into a new store."""
    with (tempfile.TemporaryDirectory(dir=directory) as run_dir,
          PacketStore(Path(run_dir) / "packets.sqlite", synchronous=synchronous) as store):
        batches = [packets(batch, start) for start in range(0, total, batch)]
        started = time.perf_counter()
        for messages in batches:
            store.store(messages)
        elapsed = time.perf_counter() - started
        assert store.count() == total, f"stored {store.count()} of {total}"
    return total / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--packets", type=int, default=2000, help="packets per run for one commit per packet")
    parser.add_argument("--dir", type=Path, default=Path(__file__).resolve().parent.parent / "out")
    args = parser.parse_args()
    args.dir.mkdir(parents=True, exist_ok=True)
    print(f"packet store throughput, median of {args.runs} runs, store under {args.dir}")
    print(f"{'synchronous':<12} {'per commit':>11} {'packets':>8} {'packets/s':>11} {'min':>10} {'max':>10}")
    for synchronous in ("FULL", "NORMAL"):
        for batch, total in ((1, args.packets), (50, args.packets * 10), (500, args.packets * 20)):
            rates = [one_run(args.dir, synchronous, total, batch) for _ in range(args.runs)]
            print(f"{synchronous:<12} {batch:>11} {total:>8} {statistics.median(rates):>11.0f} "
                  f"{min(rates):>10.0f} {max(rates):>10.0f}")


if __name__ == "__main__":
    main()
