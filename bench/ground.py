"""The ground station's figures: ingest rate, dashboard latency, and how many UAVs one process keeps up with.

    .venv/bin/python bench/ground.py [--runs 3] [--packets 30000] [--no-browser] [--no-fleet]

Everything real: a mosquitto of the bench's own (with the ground settings of docs/ground.md), a
throwaway PostgreSQL 15 (initdb in a temp dir, as the tests do), `ground serve` as a process, the
load from `bench/fleet_load.py` in a child process, headless Chromium for the page. Printed:
1. store rate: `Database.store` alone, batches of 1000 packets (the engine's ceiling), median of runs;
2. ingest rate: packets/s from mosquitto through `ground serve` into the database, committed and
   acked: the packets are queued for the ground's session while it is stopped, then drained (so the
   publisher's speed does not enter), median of runs;
3. dashboard latency: a slot report's `ts` (stamped by the publisher when it publishes) to the page
   having drawn it (the page's clock; same machine), 10 UAVs at 10 slots/s for 15 s, p50/p99/max;
4. the most UAVs one `ground serve` (PostgreSQL) keeps up with, each publishing as a companion at the
   demo's speed does (10 slots/s, 4.4 packets a slot): doubling N until the ground falls behind
   (not all stored within 2 s of the publisher's last ack) or the publisher cannot keep its schedule.
"""

from __future__ import annotations

import argparse
import getpass
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# This file is bench/ground.py: its own folder first on the path would shadow the `ground` package.
sys.path[:] = [entry for entry in sys.path if Path(entry or ".").resolve() != ROOT / "bench"]
sys.path.insert(0, str(ROOT / "tests"))

from postgres_server import PostgresServer  # noqa: E402  (tests/ holds the throwaway server)

from ground.db.database import Database, open_database  # noqa: E402
from ground.messages import Packet  # noqa: E402

# What the ingest's speed and durability depend on: printed with the figures (the throwaway server's
# settings are tests/postgres_server.py's: initdb's defaults plus fsync=on).
SERVER_SETTINGS = ("server_version", "synchronous_commit", "fsync", "wal_sync_method", "shared_buffers")
GROUND_BROKER = "max_queued_messages 1000000\nmax_inflight_messages 10000\n"


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class Mosquitto:
    def __init__(self, directory: Path) -> None:
        self.port = free_port()
        config = directory / "mosquitto.conf"
        config.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\npersistence false\n"
                          f"user {getpass.getuser()}\n{GROUND_BROKER}")
        self.process = subprocess.Popen(["/usr/sbin/mosquitto", "-c", str(config)], stderr=subprocess.DEVNULL)
        wait(lambda: _answers(self.port), 10, "mosquitto")

    def stop(self) -> None:
        self.process.terminate()
        self.process.wait(10)


def _answers(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
        return True
    except OSError:
        return False


def wait(condition: Callable[[], bool], timeout: float, what: str, poll: float = 0.05) -> float:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out waiting for {what}")
        time.sleep(poll)
    return time.monotonic()


class Ground:
    def __init__(self, port: int, db: str, directory: Path) -> None:
        self.args = [sys.executable, "-m", "ground", "serve", "--mqtt", f"mqtt://127.0.0.1:{port}",
                     "--db", db,
                     "--http", "127.0.0.1:0"]
        self.directory = directory
        self.process: subprocess.Popen[bytes] | None = None
        self.url = ""

    def start(self) -> Ground:
        out, err = self.directory / "ground.out", self.directory / "ground.err"
        with out.open("wb") as o, err.open("wb") as e:
            self.process = subprocess.Popen(self.args, stdout=o, stderr=e)
        wait(lambda: "subscribed to" in err.read_text(), 30, "ground serve")
        self.url = out.read_text().split("dashboard at ", 1)[1].split()[0].rstrip("/")
        return self

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            self.process.wait(15)


def load(port: int, *args: str) -> dict[str, float]:
    command = [sys.executable, str(ROOT / "bench" / "fleet_load.py"), "--port", str(port), *args]
    result = subprocess.run(command,
                            capture_output=True, text=True, check=True, timeout=600)
    document: dict[str, float] = json.loads(result.stdout.strip().splitlines()[-1])
    return document


def count(db: Database) -> int:
    return int(db.query("SELECT COUNT(*) FROM packet")[0][0])


def store_rate(url: str, packets: int) -> float:
    with open_database(url) as db:
        db.migrate()
        records = [Packet("bench", f"c{i % 4}n{i % 16}", i % 4, i % 16, i // 16, 1.0, i // 64, 1.0, 1.0,
                          '{"schema":"fast-or-slow/iot-packet/1"}') for i in range(packets)]
        started = time.perf_counter()
        for i in range(0, packets, 1000):
            db.store(records[i:i + 1000])
        rate = packets / (time.perf_counter() - started)
        assert count(db) == packets
    return rate


def ingest_rate(url: str, packets: int, directory: Path) -> float:
    broker = Mosquitto(directory)
    ground = Ground(broker.port, url, directory)
    try:
        ground.start()  # the session and its subscriptions exist at the broker from now on
        ground.stop()
        load(broker.port, "--uavs", "20", "--flood", str(packets))  # queued for the stopped ground
        with open_database(url) as db:
            ground.start()
            first = wait(lambda: count(db) > 0, 60, "the first packet", poll=0.01)
            start_count = count(db)
            last = wait(lambda: count(db) >= packets, 300, "every packet", poll=0.02)
            assert count(db) == packets
        return (packets - start_count) / (last - first)
    finally:
        ground.stop()
        broker.stop()


def latency(directory: Path, uavs: int = 10, duration: float = 15.0) -> list[float]:
    from playwright.sync_api import sync_playwright

    broker = Mosquitto(directory)
    ground = Ground(broker.port, f"sqlite:///{directory / 'latency.sqlite'}", directory).start()
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
            page = browser.new_page()
            page.goto(ground.url + "/")
            page.wait_for_function("window.__snapshots > 0")
            load(broker.port, "--uavs", str(uavs), "--duration", str(duration))
            page.wait_for_timeout(1000)  # the last snapshots drawn (not a measurement: they are all kept)
            latencies: list[float] = page.evaluate("window.__latencies")
            browser.close()
    finally:
        ground.stop()
        broker.stop()
    return latencies


def keeps_up(url: str, uavs: int, directory: Path, duration: float = 10.0) -> tuple[bool, dict[str, float]]:
    broker = Mosquitto(directory)
    ground = Ground(broker.port, url, directory).start()
    try:
        with open_database(url) as db:
            before = count(db)
            published = load(broker.port, "--uavs", str(uavs), "--duration", str(duration),
                             "--prefix", f"n{uavs}-")
            acked = time.monotonic()
            target = before + published["packets"]
            try:
                done = wait(lambda: count(db) >= target, 30, "the ground to catch up", poll=0.02)
                lag = done - acked
            except RuntimeError:
                lag = float("inf")
    finally:
        ground.stop()
        broker.stop()
    schedule_kept = published["offered_s"] <= duration * 1.05 and published["acked_s"] <= duration + 2.0
    figures = {"packets_per_s": published["packets"] / duration, "slots_per_s": published["slots"] / duration,
               "catch_up_s": lag, "publisher_s": published["acked_s"], "schedule_kept": schedule_kept}
    return schedule_kept and lag <= 2.0, figures


CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]


def verdict(ok: bool, figures: dict[str, float]) -> str:
    if ok:
        return "keeps up"
    if not figures["schedule_kept"]:
        # The load generator could not publish at the fleet's rate: the limit found is its own.
        return "the publisher fell behind its schedule (not the ground's limit)"
    return "falls behind"


def listed(rates: list[float]) -> str:
    return ", ".join(f"{rate:,.0f}" for rate in rates)


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--packets", type=int, default=30000)
    p.add_argument("--no-browser", action="store_true")
    p.add_argument("--no-fleet", action="store_true", help="skip 4. (the longest)")
    args = p.parse_args()
    print(f"load average at the start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    server = PostgresServer().start()
    work = Path(tempfile.mkdtemp(prefix="bench-ground-"))
    try:
        with open_database(server.new_database()) as db:
            settings = ", ".join(f"{name} {db.query(f'SHOW {name}')[0][0]}" for name in SERVER_SETTINGS)
        print(f"PostgreSQL {settings}")
        engines = {"postgresql": server.new_database, "sqlite": lambda: f"sqlite:///{tempfile.mktemp(dir=work)}"}
        print("1. store rate, Database.store in batches of 1000 (packets/s, median of runs)")
        for name, new in engines.items():
            rates = [store_rate(new(), 20000) for _ in range(args.runs)]
            print(f"   {name:<10} {statistics.median(rates):>9,.0f}   runs: {listed(rates)}")
        print(f"2. ingest rate, mosquitto -> ground serve -> database, {args.packets} queued packets "
              "(packets/s, median of runs)")
        for name, new in engines.items():
            rates = []
            for run in range(args.runs):
                directory = work / f"ingest-{name}-{run}"
                directory.mkdir()
                rates.append(ingest_rate(new(), args.packets, directory))
            print(f"   {name:<10} {statistics.median(rates):>9,.0f}   runs: {listed(rates)}")
        if not args.no_browser:
            directory = work / "latency"
            directory.mkdir()
            values = latency(directory)
            print(f"3. dashboard latency, MQTT publish -> drawn in Chromium, 10 UAVs x 10 slots/s, "
                  f"{len(values)} updates: p50 {1000 * percentile(values, 0.5):.0f} ms, "
                  f"p99 {1000 * percentile(values, 0.99):.0f} ms, max {1000 * max(values):.0f} ms")
        if not args.no_fleet:
            fleet(server)
        print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    finally:
        server.cleanup()


def fleet(server: PostgresServer) -> None:
    """4.: doubling the fleet from 25 UAVs until one ground serve falls behind."""
    work = Path(tempfile.mkdtemp(prefix="bench-ground-fleet-"))
    print("4. UAVs one ground serve (PostgreSQL) keeps up with, each at the demo's rate "
          "(10 slots/s, 4.4 packets/slot)")
    best = 0
    uavs = 25
    while uavs <= 3200:
        directory = work / f"fleet-{uavs}"
        directory.mkdir()
        ok, figures = keeps_up(server.new_database(), uavs, directory)
        print(f"   {uavs:>5} UAVs: {figures['packets_per_s']:>8,.0f} packets/s + "
              f"{figures['slots_per_s']:,.0f} slot reports/s offered, publisher done in "
              f"{figures['publisher_s']:.1f} s, ground caught up "
              f"{figures['catch_up_s']:.2f} s later: {verdict(ok, figures)}")
        if not ok:
            break
        best = uavs
        uavs *= 2
    print(f"   most UAVs kept up with: {best} (at the demo's 10x speed; {best * 10} flying in real time)"
          f"{'' if figures['schedule_kept'] else ', at least: the publisher was the limit'}")


if __name__ == "__main__":
    main()
