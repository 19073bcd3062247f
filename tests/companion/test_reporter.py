"""The reporter against a real mosquitto: retained status with a Last Will, slots, events, outages."""

from __future__ import annotations

import asyncio
import contextlib
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import aiomqtt
from mqtt_broker import MosquittoBroker
from waiting import wait_for

from companion.iot.broker import Backoff
from companion.report.reporter import Reporter

V311 = aiomqtt.ProtocolVersion.V311


async def gather_messages(client: aiomqtt.Client, count: int, within_s: float) -> list[tuple[str, Any, bool]]:
    """(topic, decoded payload, retain flag) of the next `count` messages, or fewer after `within_s`."""
    received: list[tuple[str, Any, bool]] = []

    async def take() -> None:
        async for message in client.messages:
            assert isinstance(message.payload, bytes)
            received.append((message.topic.value, json.loads(message.payload), message.retain))
            if len(received) == count:
                return

    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(take(), within_s)
    return received


async def retained_status(port: int, uav_id: str) -> dict[str, Any] | None:
    async with aiomqtt.Client("127.0.0.1", port, protocol=V311) as watcher:
        await watcher.subscribe(f"fastorslow/uav/{uav_id}/status", qos=1)
        got = await gather_messages(watcher, 1, 2.0)
    return got[0][1] if got else None


async def test_online_slots_events_and_a_clean_offline(mosquitto: MosquittoBroker) -> None:
    async with aiomqtt.Client("127.0.0.1", mosquitto.port, protocol=V311) as ground:
        await ground.subscribe("fastorslow/uav/u1/#", qos=1)
        reporter = Reporter(mosquitto.url, uav_id="u1", backoff=Backoff(0.05, 0.3))
        reporter.online()
        reporter.slot({"slot": 3, "cell": 0, "location": 2, "energy": 117, "speed_level": 1, "d": 4})
        reporter.event("charge", {"phase": "landed", "nan_reading": float("nan"), "schema": "mine"})
        got = await gather_messages(ground, 3, 5.0)
        await reporter.offline()
        got += await gather_messages(ground, 1, 3.0)
    by_topic = {topic: payload for topic, payload, _ in got[:3]}
    assert by_topic["fastorslow/uav/u1/status"]["state"] == "online"
    assert by_topic["fastorslow/uav/u1/slot"]["speed_level"] == 1
    assert by_topic["fastorslow/uav/u1/event"] == {
        "schema": "fast-or-slow/uav-event/1", "uav_id": "u1", "kind": "charge", "phase": "landed",
        "nan_reading": None, "ts": by_topic["fastorslow/uav/u1/event"]["ts"],
    }
    for payload in by_topic.values():
        assert payload["schema"].startswith("fast-or-slow/uav-") and abs(payload["ts"] - time.time()) < 60
    assert got[3][0] == "fastorslow/uav/u1/status" and got[3][1]["state"] == "offline"
    assert await retained_status(mosquitto.port, "u1") == got[3][1]


REPORTER_SCRIPT = """
import asyncio, sys
from companion.report.reporter import Reporter

async def main() -> None:
    reporter = Reporter(sys.argv[1], uav_id="lwt", keepalive=5)
    reporter.online()
    while not reporter.connected:
        await asyncio.sleep(0.01)
    print("online", flush=True)
    await asyncio.sleep(60)

asyncio.run(main())
"""


async def test_last_will_marks_offline_when_the_process_dies(mosquitto: MosquittoBroker) -> None:
    # A child process of its own, so that it can die without a word (SIGKILL).
    process = subprocess.Popen(  # noqa: ASYNC220 - started once; its output is read in a thread
        [sys.executable, "-c", REPORTER_SCRIPT, mosquitto.url], stdout=subprocess.PIPE, text=True
    )
    try:
        assert process.stdout is not None
        line = await asyncio.wait_for(asyncio.to_thread(process.stdout.readline), 20)
        assert line.strip() == "online"
        status = await retained_status(mosquitto.port, "lwt")
        assert status is not None and status["state"] == "online"
        async with aiomqtt.Client("127.0.0.1", mosquitto.port, protocol=V311) as ground:
            await ground.subscribe("fastorslow/uav/lwt/status", qos=1)
            assert (await gather_messages(ground, 1, 2.0))[0][1]["state"] == "online"  # the retained one
            process.kill()  # no offline() and no DISCONNECT: only the broker can say it
            got = await gather_messages(ground, 1, 5.0)
        assert got and got[0][1]["state"] == "offline" and got[0][1]["schema"] == "fast-or-slow/uav-status/1"
        assert (await retained_status(mosquitto.port, "lwt") or {}).get("state") == "offline"
    finally:
        process.kill()
        process.wait()


async def test_reporter_never_blocks_and_keeps_events_through_a_broker_outage(tmp_path: Path) -> None:
    broker = MosquittoBroker(tmp_path, persistence=True)
    broker.start()
    try:
        # A ground station with a persistent session: the broker keeps its QoS 1 events while it is away.
        ground_session = {"identifier": "ground", "clean_session": False, "protocol": V311}
        async with aiomqtt.Client("127.0.0.1", broker.port, **ground_session) as ground:
            await ground.subscribe("fastorslow/uav/u2/event", qos=1)
        reporter = Reporter(broker.url, uav_id="u2", slot_queue=16, backoff=Backoff(0.05, 0.3))
        reporter.online()
        assert await wait_for(lambda: reporter.connected, 5)
        reporter.event("mode", {"n": 0})
        assert await wait_for(lambda: reporter.events_published == 1, 5)

        broker.stop()
        started = time.perf_counter()
        for n in range(1, 21):
            reporter.event("fault", {"n": n})
        for slot in range(100):
            reporter.slot({"slot": slot})
        assert time.perf_counter() - started < 0.05  # queued, not sent: the flight does not wait
        await asyncio.sleep(1.0)  # the reporter retries against a broker that is not there
        assert not reporter.connected and reporter.events_waiting == 20
        assert reporter.slots_dropped == 100 - 16

        broker.start()
        assert await wait_for(lambda: reporter.events_waiting == 0, 10)
        assert reporter.connections >= 2
        assert await wait_for(lambda: reporter.slots_published == 16, 5)
        await reporter.offline()

        async with aiomqtt.Client("127.0.0.1", broker.port, **ground_session) as ground:
            await ground.subscribe("fastorslow/uav/u2/event", qos=1)
            got = await gather_messages(ground, 21, 5.0)
        assert [payload["n"] for _, payload, _ in got] == list(range(21))
    finally:
        broker.stop()


async def test_without_a_broker_the_reporter_reports_nowhere_and_never_fails() -> None:
    reporter = Reporter(None, uav_id="solo")
    reporter.online()
    reporter.slot({"slot": 0})
    reporter.event("mode", {"to": "offboard"})
    await reporter.offline()
    assert not reporter.connected
