"""A ground station's view of the companion's reports: subscribes in a thread of its own."""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
from typing import Any

import aiomqtt

from companion.iot.broker import BrokerAddress


class MqttListener:
    """Collects every message under `topic` (JSON payloads) until `stop()`."""

    def __init__(self, url: str, topic: str) -> None:
        self.address = BrokerAddress.parse(url)
        self.topic = topic
        self.messages: list[tuple[str, dict[str, Any]]] = []
        self._subscribed = threading.Event()
        self._loop = asyncio.new_event_loop()
        self._task: asyncio.Task[None] | None = None
        self.error: aiomqtt.MqttError | None = None
        """Why the subscription ended before `stop()`: the broker went away (later messages are missing)."""
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        if not self._subscribed.wait(5.0):
            raise RuntimeError(f"could not subscribe to {topic} on {url}")

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._task = self._loop.create_task(self._listen())
        with contextlib.suppress(asyncio.CancelledError):
            try:
                self._loop.run_until_complete(self._task)
            except aiomqtt.MqttError as exc:  # kept for stop(): a thread's exception reaches no test
                self.error = exc

    async def _listen(self) -> None:
        async with aiomqtt.Client(self.address.host, self.address.port, identifier="e2e-ground") as client:
            await client.subscribe(self.topic, qos=1)
            self._subscribed.set()
            async for message in client.messages:
                payload = message.payload
                text = payload.decode() if isinstance(payload, bytes | bytearray) else str(payload)
                self.messages.append((str(message.topic), json.loads(text)))

    def stop(self) -> None:
        """Ends the subscription; raises if it had already ended on its own (messages may be missing)."""
        if self._task is not None and not self._task.done():
            self._loop.call_soon_threadsafe(self._task.cancel)
        self._thread.join(5.0)
        if self.error is not None:
            raise RuntimeError(f"the listener on {self.topic} lost the broker before stop(): {self.error}")

    def on(self, leaf: str) -> list[dict[str, Any]]:
        return [document for topic, document in list(self.messages) if topic.endswith("/" + leaf)]
