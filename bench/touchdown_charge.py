"""The true charge at each touchdown at the station over `companion demo` runs (the mock's ground truth).

Every battery swap must land with PX4's LOW threshold (BAT_LOW_THR, 15 %) still unused. Prints each
run's touchdown charges, their minimum and median over all runs, and the realized gain beside the
expected one (the cost of the landing reserve shows there).

    .venv/bin/python bench/touchdown_charge.py [--seeds 0,1,2] [--speedup 10] [--scenario paper]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

LOW = 0.15


def run(seed: int, speedup: float, scenario: str, out: Path) -> dict[str, Any]:
    done = subprocess.run([sys.executable, "-m", "companion", "demo", "--scenario", scenario,
                           "--seed", str(seed), "--speedup", str(speedup), "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=900)
    lines = done.stdout.strip().splitlines()
    summary: dict[str, Any] = json.loads(lines[-1]) if lines else {"outcome": f"exit {done.returncode}"}
    return summary


def rounded(value: Any) -> Any:
    return None if value is None else round(float(value), 2)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--speedup", type=float, default=10.0)
    p.add_argument("--scenario", default="paper")
    args = p.parse_args()
    touchdowns: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in (int(s) for s in args.seeds.split(",")):
            d = run(seed, args.speedup, args.scenario, Path(tmp) / f"seed{seed}")
            charges = [float(c) for c in d.get("touchdown_charges") or []]
            touchdowns += charges
            print(f"seed {seed}: outcome {d.get('outcome')}, swaps {d.get('battery_swaps')}, touchdown "
                  f"{', '.join(f'{100 * c:.1f} %' for c in charges) or '-'}, realized gain "
                  f"{rounded(d.get('realized_gain'))} (expected {rounded(d.get('expected_gain'))})")
    if touchdowns:
        print(f"touchdowns {len(touchdowns)}: min {100 * min(touchdowns):.1f} %, median "
              f"{100 * statistics.median(touchdowns):.1f} % (PX4's LOW threshold {100 * LOW:.0f} %: "
              f"{'kept' if min(touchdowns) >= LOW else 'NOT kept'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
