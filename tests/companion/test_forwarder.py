"""The forwarder against a real mosquitto: every packet reaches the ground, marked only after PUBACK."""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import aiomqtt
import pytest
from iot_traffic import traffic
from mqtt_broker import MosquittoBroker
from waiting import wait_for

from companion.iot.broker import Backoff
from companion.iot.forwarder import Forwarder
from companion.iot.packet_store import PacketStore, Received

V311 = aiomqtt.ProtocolVersion.V311


def fill(store: PacketStore, messages: list[tuple[str, bytes]]) -> None:
    outcome = store.store([Received(topic, payload, time.time()) for topic, payload in messages])
    assert len(outcome.new) == len(messages)


class Ground:
    """A ground station subscribed to the UAV's data topic, collecting (node, seq) of what arrives."""

    def __init__(self) -> None:
        self.seen: list[tuple[str, int]] = []
        self.task: asyncio.Task[None] | None = None

    async def listen(self, port: int, uav_id: str, ready: asyncio.Event) -> None:
        async with aiomqtt.Client("127.0.0.1", port, protocol=V311) as client:
            await client.subscribe(f"fastorslow/uav/{uav_id}/data", qos=1)
            ready.set()
            async for message in client.messages:
                assert isinstance(message.payload, bytes)
                envelope = json.loads(message.payload)
                assert envelope["schema"] == "fast-or-slow/uav-data/1" and envelope["uav_id"] == uav_id
                self.seen.append((envelope["packet"]["node"], envelope["packet"]["seq"]))

    async def start(self, port: int, uav_id: str) -> None:
        ready = asyncio.Event()
        self.task = asyncio.create_task(self.listen(port, uav_id, ready))
        await asyncio.wait_for(ready.wait(), 5)

    async def stop(self) -> None:
        if self.task is not None:
            self.task.cancel()
            await asyncio.gather(self.task, return_exceptions=True)


def expected(messages: list[tuple[str, bytes]]) -> set[tuple[str, int]]:
    return {(json.loads(payload)["node"], json.loads(payload)["seq"]) for _, payload in messages}


async def test_forwards_every_stored_packet(
    mosquitto: MosquittoBroker, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    messages = traffic(60)
    ground = Ground()
    await ground.start(mosquitto.port, "u1")
    with PacketStore(tmp_path / "packets.sqlite") as store:
        fill(store, messages)
        forwarder = Forwarder(store, mosquitto.url, uav_id="u1", batch=25, idle_s=0.05)
        forwarder.start()
        assert await wait_for(lambda: store.count_waiting() == 0, 10)
        assert await wait_for(lambda: len(ground.seen) == 60, 5)
        await forwarder.stop()
        assert forwarder.forwarded == store.count_forwarded() == 60
    await ground.stop()
    assert set(ground.seen) == expected(messages)
    assert not [r for r in caplog.records if "pending publish calls" in r.getMessage()]


class SlowMarkingStore(PacketStore):
    """A store whose marking of forwarded packets waits until the test lets it commit."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.marking = threading.Event()
        self.release = threading.Event()

    def mark_forwarded(self, ids: Iterable[int], at: float | None = None) -> int:
        self.marking.set()
        self.release.wait(10)
        return super().mark_forwarded(ids, at)


async def test_a_stop_while_the_store_commits_still_counts_what_it_marked(
    mosquitto: MosquittoBroker, tmp_path: Path
) -> None:
    with SlowMarkingStore(tmp_path / "packets.sqlite") as store:
        fill(store, traffic(10))
        forwarder = Forwarder(store, mosquitto.url, uav_id="u4", idle_s=0.05)
        forwarder.start()
        assert await wait_for(store.marking.is_set, 10)  # acked by the ground broker, being marked
        stopping = asyncio.create_task(forwarder.stop())
        await asyncio.sleep(0.1)
        store.release.set()
        await stopping
        assert await wait_for(lambda: store.count_forwarded() == 10, 5)
        assert forwarder.forwarded == 10


async def test_marked_forwarded_only_after_the_puback(mosquitto: MosquittoBroker, tmp_path: Path) -> None:
    ground = Ground()
    await ground.start(mosquitto.port, "u2")
    with PacketStore(tmp_path / "packets.sqlite") as store:
        forwarder = Forwarder(store, mosquitto.url, uav_id="u2", idle_s=0.05, backoff=Backoff(1.0, 1.0))
        forwarder.start()
        assert await wait_for(lambda: forwarder.connected, 5)
        mosquitto.pause()  # the link stays up, the broker answers nothing: no PUBACK
        messages = traffic(20)
        fill(store, messages)
        await asyncio.sleep(1.0)  # the forwarder has sent its PUBLISHes by now
        assert store.count_forwarded() == 0 and forwarder.forwarded == 0
        mosquitto.resume()
        assert await wait_for(lambda: store.count_waiting() == 0, 10)
        assert await wait_for(lambda: len(ground.seen) == 20, 5)

        # Now a broker that dies with the PUBLISHes unanswered: they are lost there, kept here.
        mosquitto.pause()
        more = traffic(32)[20:]
        fill(store, more)
        await asyncio.sleep(0.5)
        mosquitto.kill()
        await asyncio.sleep(0.2)
        assert store.count_waiting() == 12
        await ground.stop()
        mosquitto.start()
        await ground.start(mosquitto.port, "u2")  # before the forwarder's next attempt, 1 s later
        assert await wait_for(lambda: store.count_waiting() == 0, 10)
        assert await wait_for(lambda: len(ground.seen) >= 32, 5)
        await forwarder.stop()
        assert forwarder.connections >= 2
    await ground.stop()
    assert set(ground.seen) == expected(messages + more)


async def test_waits_for_a_ground_broker_that_is_down(
    mosquitto_factory: Callable[..., MosquittoBroker], tmp_path: Path
) -> None:
    broker = mosquitto_factory()
    broker.stop()
    with PacketStore(tmp_path / "packets.sqlite") as store:
        messages = traffic(30)
        fill(store, messages)
        forwarder = Forwarder(store, broker.url, uav_id="u3", idle_s=0.05, backoff=Backoff(0.05, 0.2))
        forwarder.start()
        await asyncio.sleep(0.8)
        assert store.count_forwarded() == 0 and not forwarder.connected
        broker.start()
        ground = Ground()
        await ground.start(broker.port, "u3")
        fill(store, traffic(36)[30:])  # and what is collected meanwhile
        assert await wait_for(lambda: store.count_waiting() == 0, 10)
        await forwarder.stop()
        assert store.count_forwarded() == 36
    await asyncio.sleep(0.2)
    await ground.stop()
    # The first 30 may have gone out before the ground subscribed; the 6 collected after must arrive.
    assert expected(traffic(36)[30:]) <= set(ground.seen)
