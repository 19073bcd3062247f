"""The IoT collector through a real mosquitto: packets stored per second, latency, and event-loop lag.

    .venv/bin/python bench/iot_collector.py [--runs 3] [--packets 3000] [--rate 300]

A publisher in a child process (so its CPU is not the collector's) sends packets with QoS 1 to a
mosquitto of the bench's own; the collector, in this process, stores each before acking it
(SQLite, synchronous=FULL, on the disk under out/). Two loads: a steady `--rate` packets/s (the
demo's order of magnitude, well above what the `paper` nodes send) and a flood as fast as the
publisher can go. Printed, medians over the runs:
- stored/s: packets stored per second over the run;
- latency: publish → committed in the store (the packet carries its publish time), median and p99;
- loop lag: how late a 5 ms asyncio timer fires while collecting (the flight's setpoint stream lives
  in the same loop), median, p99 and max, next to the same timer with the collector idle.
"""

from __future__ import annotations

import argparse
import asyncio
import getpass
import json
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from companion.iot.collector import IotCollector
from companion.iot.packet_store import PacketStore
from companion.ports import free_port

PUBLISHER = """
import asyncio, json, sys, time
import aiomqtt

async def main() -> None:
    port, count, rate = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    async with aiomqtt.Client("127.0.0.1", port, identifier="bench-nodes",
                              protocol=aiomqtt.ProtocolVersion.V311, max_inflight_messages=100) as client:
        client.pending_calls_threshold = 1000  # 100 publishes in flight at once is the point here
        start = time.monotonic()
        pending = []
        for i in range(count):
            if rate > 0:
                delay = start + i / rate - time.monotonic()
                if delay > 0:
                    await asyncio.sleep(delay)
            cell, node, seq = (i // 16) % 4, i % 16, i // 64
            payload = json.dumps({"schema": "fast-or-slow/iot-packet/1", "node": f"c{cell}n{node}",
                                  "cell": cell, "node_index": node, "seq": seq, "ts": time.time(),
                                  "slot": seq})
            topic = f"fastorslow/iot/{cell}/{node}"
            pending.append(asyncio.ensure_future(client.publish(topic, payload, qos=1)))
            if len(pending) >= 100:
                await asyncio.gather(*pending)
                pending.clear()
        await asyncio.gather(*pending)

asyncio.run(main())
"""


def start_mosquitto(directory: Path) -> tuple[subprocess.Popen[bytes], int]:
    port = free_port("tcp")
    config = directory / "mosquitto.conf"
    config.write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n"
                      f"user {getpass.getuser()}\nmax_queued_messages 100000\n")
    broker = subprocess.Popen(["/usr/sbin/mosquitto", "-c", str(config)], stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 10
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return broker, port
        except OSError:
            if time.monotonic() > deadline:
                broker.kill()
                raise RuntimeError("mosquitto did not start") from None
            time.sleep(0.05)


async def loop_lag(stop: asyncio.Event, lags: list[float]) -> None:
    """How late a 5 ms timer fires, again and again, until `stop`."""
    loop = asyncio.get_running_loop()
    while not stop.is_set():
        asked = loop.time()
        await asyncio.sleep(0.005)
        lags.append(loop.time() - asked - 0.005)


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


async def one_run(port: int, directory: Path, count: int, rate: float, run: int) -> dict[str, float]:
    path = directory / f"run-{run}-{rate:g}.sqlite"
    with PacketStore(path) as store:
        collector = IotCollector(store, f"mqtt://127.0.0.1:{port}",
                                 client_id=f"bench-collector-{run}-{rate:g}")
        collector.start()
        assert await collector.wait_subscribed(10)
        stop, lags = asyncio.Event(), []
        ticking = asyncio.create_task(loop_lag(stop, lags))
        started = time.perf_counter()
        publisher = await asyncio.create_subprocess_exec(
            sys.executable, "-c", PUBLISHER, str(port), str(count), str(rate))
        while collector.stored_count() < count:  # noqa: ASYNC110 - the counter is what is measured
            await asyncio.sleep(0.005)
        elapsed = time.perf_counter() - started
        await publisher.wait()
        stop.set()
        await ticking
        await collector.stop()
        latencies = [stored.received_at - json.loads(stored.packet.payload)["ts"]
                     for stored in store.packets()]
    # received_at is stamped when the batch is handed to the store; the commit follows within the batch.
    return {"stored_per_s": count / elapsed,
            "latency_median_ms": 1000 * statistics.median(latencies),
            "latency_p99_ms": 1000 * percentile(latencies, 0.99),
            "lag_median_ms": 1000 * statistics.median(lags),
            "lag_p99_ms": 1000 * percentile(lags, 0.99), "lag_max_ms": 1000 * max(lags)}


async def idle_lag(seconds: float) -> dict[str, float]:
    stop, lags = asyncio.Event(), []
    ticking = asyncio.create_task(loop_lag(stop, lags))
    await asyncio.sleep(seconds)
    stop.set()
    await ticking
    return {"lag_median_ms": 1000 * statistics.median(lags), "lag_p99_ms": 1000 * percentile(lags, 0.99),
            "lag_max_ms": 1000 * max(lags)}


async def main_async(args: argparse.Namespace) -> None:
    args.dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=args.dir) as work:
        broker, port = start_mosquitto(Path(work))
        try:
            idle = [await idle_lag(2.0) for _ in range(args.runs)]
            print(f"IoT collector through mosquitto, median of {args.runs} runs, "
                  f"{args.packets} packets a run")
            print(f"{'load':<14} {'stored/s':>9} {'lat med':>8} {'lat p99':>8} {'lag med':>8} {'lag p99':>8} "
                  f"{'lag max':>8}   (ms)")
            row = {key: statistics.median(r[key] for r in idle) for key in idle[0]}
            print(f"{'idle':<14} {'':>9} {'':>8} {'':>8} {row['lag_median_ms']:>8.2f} "
                  f"{row['lag_p99_ms']:>8.2f} {row['lag_max_ms']:>8.2f}")
            for label, rate in ((f"{args.rate:g}/s steady", args.rate), ("flood", 0.0)):
                runs = [await one_run(port, Path(work), args.packets, rate, run) for run in range(args.runs)]
                row = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
                print(f"{label:<14} {row['stored_per_s']:>9.0f} {row['latency_median_ms']:>8.2f} "
                      f"{row['latency_p99_ms']:>8.2f} {row['lag_median_ms']:>8.2f} {row['lag_p99_ms']:>8.2f} "
                      f"{row['lag_max_ms']:>8.2f}")
        finally:
            broker.terminate()
            broker.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--packets", type=int, default=3000)
    parser.add_argument("--rate", type=float, default=300.0, help="packets/s of the steady load")
    parser.add_argument("--dir", type=Path, default=Path(__file__).resolve().parent.parent / "out")
    asyncio.run(main_async(parser.parse_args()))


if __name__ == "__main__":
    main()
