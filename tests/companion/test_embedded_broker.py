"""The embedded amqtt broker with its clients: aiomqtt 2.5, collector, reporter, the mock's publisher."""

from __future__ import annotations

import asyncio
import sys
import warnings
from pathlib import Path

import aiomqtt
from iot_traffic import publish_all, traffic
from waiting import wait_for

from companion.iot.broker import Backoff
from companion.iot.collector import IotCollector
from companion.iot.embedded_broker import EmbeddedBroker
from companion.iot.packet_store import PacketStore
from companion.ports import free_port
from companion.report.reporter import Reporter
from sitl_mock.iot import Packet
from sitl_mock.iot_publisher import BrokerAddress as MockBrokerAddress
from sitl_mock.iot_publisher import IoTPublisher

V311 = aiomqtt.ProtocolVersion.V311


async def test_starts_without_the_entry_point_deprecation_and_delivers_qos1() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        broker = EmbeddedBroker(free_port("tcp"))
        await broker.start()
    try:
        assert not [w for w in caught if "EntryPoints is deprecated" in str(w.message)]
        received: list[bytes] = []
        async with aiomqtt.Client(broker.address.host, broker.address.port, protocol=V311) as subscriber:
            await subscriber.subscribe("demo/#", qos=1)
            async with aiomqtt.Client(broker.address.host, broker.address.port, protocol=V311) as publisher:
                for n in range(100):
                    await publisher.publish(f"demo/{n % 4}", str(n).encode(), qos=1)

            async def take() -> None:
                async for message in subscriber.messages:
                    assert isinstance(message.payload, bytes)
                    received.append(message.payload)
                    if len(received) == 100:
                        return

            await asyncio.wait_for(take(), 10)
        assert sorted(int(p) for p in received) == list(range(100))
    finally:
        await broker.stop()


async def test_the_mock_publisher_to_the_collector_through_the_embedded_broker(tmp_path: Path) -> None:
    async with EmbeddedBroker(free_port("tcp")) as broker:
        with PacketStore(tmp_path / "packets.sqlite") as store:
            collector = IotCollector(store, broker.url, client_id="embedded-collector")
            collector.start()
            assert await collector.wait_subscribed(5)
            publisher = IoTPublisher(MockBrokerAddress(broker.address.host, broker.address.port))
            publishing = asyncio.create_task(publisher.run())
            assert await wait_for(lambda: publisher.connected, 5)
            packets = [Packet(cell, node, seq, ts=0.5 * seq, slot=seq) for seq in range(10)
                       for cell in range(2) for node in range(5)]
            publisher.offer(packets)
            assert await wait_for(lambda: publisher.published == 100, 10)
            assert await wait_for(lambda: collector.stored_count() == 100, 10)
            publishing.cancel()
            await asyncio.gather(publishing, return_exceptions=True)
            await collector.stop()
            assert collector.packets_in_slot(3) == 10
            stored = {(p.packet.node, p.packet.seq) for p in store.packets()}
            assert stored == {(p.node, p.seq) for p in packets}


async def test_persistent_session_queues_for_an_absent_collector(tmp_path: Path) -> None:
    async with EmbeddedBroker(free_port("tcp")) as broker:
        with PacketStore(tmp_path / "packets.sqlite") as store:
            collector = IotCollector(store, broker.url, client_id="embedded-away", backoff=Backoff(0.05, 0.3))
            collector.start()
            assert await collector.wait_subscribed(5)
            await collector.stop()
            await publish_all(broker.address.port, traffic(30))
            collector.start()
            assert await wait_for(lambda: store.count() == 30, 10), store.count()
            await collector.stop()


async def test_reporter_status_through_the_embedded_broker() -> None:
    async with EmbeddedBroker(free_port("tcp")) as broker:
        reporter = Reporter(broker.url, uav_id="demo")
        reporter.online()
        assert await wait_for(lambda: reporter.connected, 5)
        reporter.event("mode", {"to": "offboard"})
        assert await wait_for(lambda: reporter.events_published == 1, 5)
        await reporter.offline()
        async with aiomqtt.Client(broker.address.host, broker.address.port, protocol=V311) as ground:
            await ground.subscribe("fastorslow/uav/demo/status", qos=1)
            message = await asyncio.wait_for(anext(ground.messages), 5)
        assert isinstance(message.payload, bytes) and b'"offline"' in message.payload


async def test_last_will_through_the_embedded_broker() -> None:
    """The demo's broker also says offline for a companion that dies without a word."""
    script = (
        "import asyncio, sys\n"
        "from companion.report.reporter import Reporter\n"
        "async def main():\n"
        "    reporter = Reporter(sys.argv[1], uav_id='gone')\n"
        "    reporter.online()\n"
        "    while not reporter.connected:\n"
        "        await asyncio.sleep(0.01)\n"
        "    print('online', flush=True)\n"
        "    await asyncio.sleep(60)\n"
        "asyncio.run(main())\n"
    )
    async with EmbeddedBroker(free_port("tcp")) as broker:
        child = await asyncio.create_subprocess_exec(sys.executable, "-c", script, broker.url,
                                                     stdout=asyncio.subprocess.PIPE)
        try:
            assert child.stdout is not None
            assert (await asyncio.wait_for(child.stdout.readline(), 20)).strip() == b"online"
            async with aiomqtt.Client(broker.address.host, broker.address.port, protocol=V311) as ground:
                await ground.subscribe("fastorslow/uav/gone/status", qos=1)
                retained = await asyncio.wait_for(anext(ground.messages), 5)
                assert isinstance(retained.payload, bytes) and b'"online"' in retained.payload
                child.kill()
                will = await asyncio.wait_for(anext(ground.messages), 10)
            assert isinstance(will.payload, bytes) and b'"offline"' in will.payload
        finally:
            if child.returncode is None:
                child.kill()
            await child.wait()
