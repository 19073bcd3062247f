"""The IoT collector against a real mosquitto: stored before acked, nothing lost across outages."""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sqlite3
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from iot_traffic import packet_payload, packet_topic, publish_all, traffic
from mqtt_broker import MosquittoBroker
from waiting import wait_for

from companion.iot.broker import Backoff
from companion.iot.collector import IotCollector
from companion.iot.packet_store import PacketStore


def quick() -> Backoff:
    return Backoff(first=0.05, longest=0.3)


async def test_collects_and_counts_per_slot(mosquitto: MosquittoBroker, tmp_path: Path) -> None:
    with PacketStore(tmp_path / "packets.sqlite") as store:
        collector = IotCollector(store, mosquitto.url, client_id="t-collect", backoff=quick())
        collector.start()
        assert await collector.wait_subscribed(5)
        messages = [(packet_topic(1, n), packet_payload(1, n, seq=0, slot=7)) for n in range(4)]
        messages += [(packet_topic(2, 0), packet_payload(2, 0, seq=0, slot=8))]
        messages += [(packet_topic(1, 0), packet_payload(1, 0, seq=0, slot=7))]  # a second copy
        await publish_all(mosquitto.port, messages)
        assert await wait_for(lambda: collector.stored_count() + collector.duplicate_count() == 6, 5)
        await collector.stop()
        assert collector.stored_count() == 5
        assert collector.duplicate_count() == 1
        assert [collector.packets_in_slot(slot) for slot in (7, 8, 9)] == [4, 1, 0]
        assert collector.packets_in_cell(1) == 4
        assert store.count() == 5
        assert [p.packet.node for p in store.packets()] == ["c1n0", "c1n1", "c1n2", "c1n3", "c2n0"]


async def test_malformed_payloads_are_quarantined_and_collection_goes_on(
    mosquitto: MosquittoBroker, tmp_path: Path
) -> None:
    with PacketStore(tmp_path / "packets.sqlite") as store:
        collector = IotCollector(store, mosquitto.url, client_id="t-malformed", backoff=quick())
        collector.start()
        assert await collector.wait_subscribed(5)
        bad = [
            (packet_topic(0, 0), b"\xff\xfe not json"),
            (packet_topic(0, 0), b"[1, 2]"),
            (packet_topic(0, 1), packet_payload(0, 0, seq=3)),  # topic and node disagree
            ("fastorslow/iot/zero/1", packet_payload(0, 1, seq=0)),
        ]
        good = traffic(12)
        await publish_all(mosquitto.port, bad[:2] + good[:6] + bad[2:] + good[6:])
        assert await wait_for(lambda: (collector.stored_count(), collector.quarantined_count()) == (12, 4), 5)
        await collector.stop()
        reasons = [q.reason for q in store.quarantined()]
        assert reasons[0].startswith("payload is not JSON")
        assert "JSON list" in reasons[1]
        assert "field 'node' is 'c0n0'" in reasons[2] or "does not match" in reasons[2]
        assert "is not fastorslow/iot/<cell>/<node>" in reasons[3]
        assert store.quarantined()[0].payload == b"\xff\xfe not json"


async def test_packets_are_stored_before_they_are_acknowledged(
    mosquitto: MosquittoBroker, tmp_path: Path
) -> None:
    """While the store cannot commit, nothing is acked: the broker keeps the packets and resends them."""
    with PacketStore(tmp_path / "packets.sqlite") as store:
        # A real failure inside SQLite: every insert aborts, as on a full or failing disk (the
        # quarantine too: a packet the store alone refuses is quarantined and acked instead).
        breaker = sqlite3.connect(tmp_path / "packets.sqlite", isolation_level=None)
        for table in ("packet", "quarantine"):
            breaker.execute(f"CREATE TRIGGER refuse_{table} BEFORE INSERT ON {table} "
                            "BEGIN SELECT RAISE(ABORT, 'disk is failing'); END")
        collector = IotCollector(store, mosquitto.url, client_id="t-before-ack", backoff=quick())
        collector.start()
        assert await collector.wait_subscribed(5)
        await publish_all(mosquitto.port, traffic(30))
        # Several failing attempts, each ending its connection.
        assert await wait_for(lambda: collector.connections >= 3, 10)
        assert store.count() == 0 and store.count_quarantined() == 0
        breaker.execute("DROP TRIGGER refuse_packet")
        breaker.execute("DROP TRIGGER refuse_quarantine")
        breaker.close()
        # Had the collector acked before storing, the broker would have nothing left to resend.
        assert await wait_for(lambda: store.count() == 30, 10)
        await collector.stop()
        assert collector.stored_count() == 30


async def test_packets_queued_at_the_broker_survive_a_broker_restart(
    mosquitto_factory: Callable[..., MosquittoBroker], tmp_path: Path
) -> None:
    broker = mosquitto_factory(persistence=True)
    with PacketStore(tmp_path / "packets.sqlite") as store:
        collector = IotCollector(store, broker.url, client_id="t-queued", backoff=quick())
        collector.start()
        assert await collector.wait_subscribed(5)
        await collector.stop()  # the companion is away; its persistent session stays at the broker
        messages = traffic(40)
        await publish_all(broker.port, messages)
        broker.restart()  # SIGTERM saves the queue to the persistence file; start reads it back
        collector.start()
        assert await wait_for(lambda: store.count() == 40, 10)
        await collector.stop()
        assert {(p.packet.topic, p.packet.payload) for p in store.packets()} == set(messages)


async def test_no_packet_lost_when_the_broker_restarts_mid_stream(
    mosquitto_factory: Callable[..., MosquittoBroker], tmp_path: Path
) -> None:
    broker = mosquitto_factory(persistence=True)
    with PacketStore(tmp_path / "packets.sqlite") as store:
        collector = IotCollector(store, broker.url, client_id="t-restart", backoff=quick())
        collector.start()
        assert await collector.wait_subscribed(5)
        messages = traffic(300)
        publishing = asyncio.create_task(publish_all(broker.port, messages, pause=0.004))
        await wait_for(lambda: store.count() >= 60, 10)
        broker.restart()
        await wait_for(lambda: store.count() >= 180, 15)
        broker.stop()
        await asyncio.sleep(0.5)  # an outage: the nodes' publisher and the collector both retry
        broker.start()
        await publishing
        assert await wait_for(lambda: store.count() == 300, 15), store.count()
        await collector.stop()
        assert collector.connections >= 3
        assert {(p.packet.topic, p.packet.payload) for p in store.packets()} == set(messages)


COLLECTOR_SCRIPT = """
import asyncio, os, signal, sys
from companion.iot.broker import Backoff
from companion.iot.collector import IotCollector
from companion.iot.packet_store import PacketStore

class DiesAfterItsFirstCommit(PacketStore):
    # SIGKILL at a state, not at a time: a batch committed, none of its acks sent, the rest to come.
    def store(self, received, rules=None):
        outcome = super().store(received, rules)
        os.kill(os.getpid(), signal.SIGKILL)
        return outcome

async def main() -> None:
    dies = sys.argv[3:] == ["--die-after-first-commit"]
    store = (DiesAfterItsFirstCommit if dies else PacketStore)(sys.argv[2])
    collector = IotCollector(store, sys.argv[1], client_id="t-crash", backoff=Backoff(0.05, 0.2))
    collector.start()
    if await collector.wait_subscribed(10):
        print("subscribed", flush=True)
    await asyncio.sleep(3600)

asyncio.run(main())
"""


class CollectorProcess:
    """The collector in a child process of its own, so that it can be killed without a word."""

    def __init__(self, broker: MosquittoBroker, path: Path) -> None:
        self.command = [sys.executable, "-c", COLLECTOR_SCRIPT, broker.url, str(path)]
        self.path = path
        self.child: subprocess.Popen[str] | None = None

    async def start(self) -> None:
        self.child = subprocess.Popen(self.command, stdout=subprocess.PIPE, text=True)  # noqa: ASYNC220
        assert self.child.stdout is not None
        line = await asyncio.wait_for(asyncio.to_thread(self.child.stdout.readline), 20)
        assert line.strip() == "subscribed"

    async def run_until_its_first_commit(self) -> int:
        """A collector that SIGKILLs itself right after its first commit; its exit status."""
        child = subprocess.Popen([*self.command, "--die-after-first-commit"])  # noqa: ASYNC220
        return await asyncio.wait_for(asyncio.to_thread(child.wait), 30)

    def kill(self) -> None:
        if self.child is not None:
            self.child.kill()
            self.child.wait()
            self.child = None

    def stored(self) -> int:
        # Read-only, so the test never competes with the collector for the write lock.
        with contextlib.closing(sqlite3.connect(f"file:{self.path}?mode=ro", uri=True)) as reader:
            return int(reader.execute("SELECT COUNT(*) FROM packet").fetchone()[0])

    def contents(self) -> set[tuple[str, bytes]]:
        with PacketStore(self.path) as reader:
            return {(p.packet.topic, p.packet.payload) for p in reader.packets()}


async def test_no_packet_lost_when_the_collector_process_is_killed_mid_stream(
    mosquitto: MosquittoBroker, tmp_path: Path
) -> None:
    """SIGKILL mid-stream (between a commit and its acks, or before the commit): the broker resends."""
    collector = CollectorProcess(mosquitto, tmp_path / "packets.sqlite")
    await collector.start()  # its persistent session exists before the nodes publish, as in the demo
    try:
        messages = traffic(400)
        publishing = asyncio.create_task(publish_all(mosquitto.port, messages, pause=0.003))
        for kill_at in (80, 200):
            assert await wait_for(lambda n=kill_at: collector.stored() >= n, 15)  # type: ignore[misc]
            collector.kill()
            await collector.start()
        await publishing
        assert await wait_for(lambda: collector.stored() == 400, 20), collector.stored()
    finally:
        collector.kill()
    assert collector.contents() == set(messages)


async def test_no_packet_lost_when_the_collector_is_killed_while_a_backlog_pours_in(
    mosquitto: MosquittoBroker, tmp_path: Path
) -> None:
    """A backlog queued at the broker arrives faster than it is stored: only the acked part may go."""
    collector = CollectorProcess(mosquitto, tmp_path / "packets.sqlite")
    await collector.start()
    collector.kill()
    messages = traffic(900)  # under mosquitto's default max_queued_messages (1000)
    await publish_all(mosquitto.port, messages)
    try:
        # Killed with a batch committed but not acked, and the rest of the backlog still to store
        # (killed at a poll instead, a starved test could find all 900 stored by then).
        assert await collector.run_until_its_first_commit() == -signal.SIGKILL
        assert 1 <= collector.stored() < 900
        await collector.start()
        assert await wait_for(lambda: collector.stored() == 900, 20), collector.stored()
    finally:
        collector.kill()
    assert collector.contents() == set(messages)
