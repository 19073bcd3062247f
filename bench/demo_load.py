"""The demo's data path under load: `companion demo` on the paper's world with K nodes per cell.

Prints, per K, the packets the mock's nodes drew, the broker acknowledged (published) and the
companion stored, and the outcome: the demo must lose nothing (stored = published = drawn).

    .venv/bin/python bench/demo_load.py                 # K = 16 (the paper), 160 (10x), 1000
    .venv/bin/python bench/demo_load.py --nodes 1000 --charges 1
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from policies.world.scenario import SHIPPED_DIR


def scenario_with(nodes: int, directory: Path) -> Path:
    text = (SHIPPED_DIR / "paper.toml").read_text()
    text = text.replace('name = "paper"', f'name = "paper-{nodes}-nodes"')
    text = text.replace("nodes_per_cell = 16", f"nodes_per_cell = {nodes}")
    path = directory / f"paper-{nodes}.toml"
    path.write_text(text)
    return path


def run(nodes: int, charges: int, speedup: float, directory: Path) -> dict[str, object]:
    scenario = scenario_with(nodes, directory)
    out = directory / f"demo-{nodes}"
    started = time.monotonic()
    command = [sys.executable, "-m", "companion", "demo", "--scenario", str(scenario),
               "--charges", str(charges), "--speedup", str(speedup), "--out", str(out), "--json"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=1800)
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    return {"nodes_per_cell": nodes, "drawn": summary["packets_drawn"],
            "published": summary["packets_published"], "stored": summary["packets_stored"],
            "quarantined": summary["packets_quarantined"],
            "outcome": summary["outcome"], "exit": result.returncode,
            "wall_s": round(time.monotonic() - started, 1)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--nodes", type=int, nargs="+", default=[16, 160, 1000])
    parser.add_argument("--charges", type=int, default=2)
    parser.add_argument("--speedup", type=float, default=10.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        print(f"{'nodes/cell':>10} {'drawn':>8} {'published':>10} {'stored':>8} {'quarantined':>11} "
              f"{'outcome':>14} {'wall s':>7}")
        for nodes in args.nodes:
            r = run(nodes, args.charges, args.speedup, Path(tmp))
            print(f"{r['nodes_per_cell']:>10} {r['drawn']:>8} {r['published']:>10} {r['stored']:>8} "
                  f"{r['quarantined']:>11} {r['outcome']:>14} {r['wall_s']:>7}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
