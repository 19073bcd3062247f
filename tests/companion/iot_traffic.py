"""IoT packets as the mock's nodes send them (the wire contract), and a publisher that never gives up."""

from __future__ import annotations

import asyncio
import json

import aiomqtt

from companion.iot.broker import settle


def packet_topic(cell: int, node_index: int) -> str:
    return f"fastorslow/iot/{cell}/{node_index}"


def packet_payload(cell: int, node_index: int, seq: int, slot: int | None = None) -> bytes:
    return json.dumps({
        "schema": "fast-or-slow/iot-packet/1", "node": f"c{cell}n{node_index}", "cell": cell,
        "node_index": node_index, "seq": seq, "ts": float(seq), "slot": seq if slot is None else slot,
    }).encode()


def traffic(count: int, *, cells: int = 2, nodes: int = 3) -> list[tuple[str, bytes]]:
    """`count` packets spread over cells × nodes, seq counting per node from 0."""
    messages = []
    for i in range(count):
        cell, node_index, seq = (i // nodes) % cells, i % nodes, i // (cells * nodes)
        messages.append((packet_topic(cell, node_index), packet_payload(cell, node_index, seq, slot=i)))
    return messages


async def publish_all(port: int, messages: list[tuple[str, bytes]], *, client_id: str = "test-nodes",
                      pause: float = 0.0, deadline: float = 30.0) -> None:
    """Publish each message with QoS 1 until the broker acknowledged it, reconnecting through outages."""
    loop = asyncio.get_running_loop()
    give_up = loop.time() + deadline
    index = 0
    while index < len(messages):
        client = aiomqtt.Client("127.0.0.1", port, identifier=client_id, timeout=2,
                                protocol=aiomqtt.ProtocolVersion.V311)
        try:
            async with client:
                while index < len(messages):
                    topic, payload = messages[index]
                    await client.publish(topic, payload, qos=1)
                    index += 1
                    if pause:
                        await asyncio.sleep(pause)
        except aiomqtt.MqttError:
            if loop.time() > give_up:
                raise
            await asyncio.sleep(0.1)
        finally:
            settle(client)
