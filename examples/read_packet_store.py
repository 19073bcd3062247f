"""Read the companion's packet store: what the IoT nodes sent, per cell, and what is still to forward.

    python examples/read_packet_store.py out/demo/packets.sqlite

The store is the SQLite file `companion fly --store FILE` (or `companion demo`) writes: every packet
once (node and seq are unique), with when it arrived and when it was forwarded to the ground.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

from companion.iot import PacketStore


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("store", type=Path)
    args = parser.parse_args(argv)
    if not args.store.is_file():
        print(f"read_packet_store: error: {args.store}: no such packet store", file=sys.stderr)
        return 2

    with PacketStore(args.store) as store:
        per_cell = Counter(stored.packet.cell for stored in store.packets())
        print(f"{store.count()} packets, {store.count_forwarded()} forwarded, "
              f"{store.count_waiting()} waiting, {store.count_quarantined()} payloads quarantined")
        for cell, count in sorted(per_cell.items()):
            print(f"cell {cell}: {count} packets")
    return 0


if __name__ == "__main__":
    sys.exit(main())
