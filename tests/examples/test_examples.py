"""Each script in examples/ runs as a user would run it, on a tiny scenario with few steps."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from companion.iot.packet_store import PacketStore, Received

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(script: str, *args: str, timeout: float = 240.0) -> str:
    done = subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True,
                          timeout=timeout, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def gain_share(output: str) -> float:
    """The `= 98.8% of the optimum` figure a training example prints."""
    found = re.search(r"= ([0-9.]+)% of the optimum", output)
    assert found is not None, output
    return float(found.group(1)) / 100.0


@pytest.mark.e2e
def test_solve_and_fly_flies_the_optimum_against_the_mock(tmp_path: Path) -> None:
    # Two slots: what tiny's battery affords on the route beside the flight world's reserve (with a
    # third, the slot the companion starts in may already be the one it leaves for the station).
    # At speedup 2, not the example's 10: `--slots` counts slots of world time, and a slot the
    # companion wakes late for, or reads stale telemetry in, is recorded without a state
    # (`Mission._catch_up`, `_slot_loop`). Beside a second CI run at speedup 10 one of the two slots
    # was lost ('1 route slots flown', once; its log was not kept): both margins are wall time, and
    # speedup 2 makes them five times wider.
    out = run("solve_and_fly.py", "--scenario", "tiny", "--slots", "2", "--speedup", "2",
              "--out", str(tmp_path))
    assert "outcome done: 2 route slots flown" in out
    assert (tmp_path / "tiny-exact-average" / "manifest.json").is_file()


@pytest.mark.slow
def test_train_d3ql_and_export_writes_an_artifact_and_a_table_that_fly_checks(tmp_path: Path) -> None:
    # Tiny's flight world leaves one route slot per battery after the first (docs/flight-world.md):
    # 1200 steps learned a policy that never flies it (gain 0); the example's default 3000 learn it.
    out = run("train_d3ql_and_export.py", "--steps", "3000", "--out", str(tmp_path))
    table = json.loads((tmp_path / "tiny-d3ql-average.json").read_text())
    assert table["format"] == "fast-or-slow/policy-table"
    assert (tmp_path / "tiny-d3ql-average" / "policy.npz").is_file()
    assert 0.0 < gain_share(out) <= 1.0 + 1e-9


@pytest.mark.slow
def test_the_gym_env_trains_with_stable_baselines3() -> None:
    out = run("gym_with_sb3.py", "--steps", "600")
    assert 0.0 < gain_share(out) <= 1.0 + 1e-9


def test_read_packet_store_counts_per_cell(tmp_path: Path) -> None:
    store_path = tmp_path / "packets.sqlite"
    with PacketStore(store_path) as store:
        received = []
        for seq, cell in enumerate((0, 1, 1, 1)):
            payload = {"schema": "fast-or-slow/iot-packet/1", "node": f"c{cell}n0", "cell": cell,
                       "node_index": 0, "seq": seq, "ts": float(seq), "slot": seq}
            received.append(Received(f"fastorslow/iot/{cell}/0", json.dumps(payload).encode(), 100.0))
        received.append(Received("fastorslow/iot/1/0", b"not json", 100.0))
        store.store(received)
    out = run("read_packet_store.py", str(store_path))
    assert "4 packets, 0 forwarded, 4 waiting, 1 payloads quarantined" in out
    assert "cell 0: 1 packets" in out and "cell 1: 3 packets" in out
    missing = subprocess.run([sys.executable, str(EXAMPLES / "read_packet_store.py"), str(tmp_path / "none")],
                             capture_output=True, text=True, check=False)
    assert missing.returncode == 2 and "no such packet store" in missing.stderr
