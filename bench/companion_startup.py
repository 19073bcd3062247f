"""What `companion fly` spends importing before it parses its arguments, with and without pymavlink.

The signed link (pymavlink) is imported only with `--mavlink-key-file`; this prints the median wall
time of a fresh interpreter importing the command line alone, and with the pymavlink link as well
(the cost a MAVSDK flight no longer pays).

    .venv/bin/python bench/companion_startup.py [--runs 9]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time


def median_s(code: str, runs: int) -> float:
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=9)
    args = parser.parse_args()
    cli = "import companion.cli, sys; assert 'pymavlink' not in sys.modules"
    both = "import companion.cli, companion.vehicle.pymavlink_vehicle"
    alone, signed = median_s(cli, args.runs), median_s(both, args.runs)
    print(json.dumps({"runs": args.runs, "companion_cli_s": round(alone, 3),
                      "with_pymavlink_s": round(signed, 3), "pymavlink_s": round(signed - alone, 3)}))


if __name__ == "__main__":
    main()
