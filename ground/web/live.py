"""Pushes the fleet's snapshot to every open dashboard (server-sent events), at most every `interval_s`.

A committed batch marks the view changed; one broadcaster task then sends one snapshot to all
listeners, so a burst of batches costs one message per listener per interval, not one per batch.
A listener that cannot keep up (its queue is full) skips snapshots: each one holds the whole state.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator, Callable
from typing import Any


class LiveFeed:
    def __init__(self, snapshot: Callable[[], dict[str, Any]], *, interval_s: float = 0.1) -> None:
        self.snapshot = snapshot
        self.interval_s = interval_s
        self._changed = asyncio.Event()
        self._listeners: set[asyncio.Queue[str]] = set()
        self.sent = 0

    def changed(self) -> None:
        """Something was stored: the next snapshot goes out within `interval_s`."""
        self._changed.set()

    @property
    def listeners(self) -> int:
        return len(self._listeners)

    async def run(self) -> None:
        while True:
            await self._changed.wait()
            self._changed.clear()
            if self._listeners:
                message = self._encode()
                for queue in self._listeners:
                    with contextlib.suppress(asyncio.QueueFull):
                        queue.put_nowait(message)
                self.sent += 1
            await asyncio.sleep(self.interval_s)

    def _encode(self) -> str:
        return json.dumps(self.snapshot(), separators=(",", ":"), allow_nan=False)

    async def stream(self) -> AsyncIterator[str]:
        """Server-sent events: the current snapshot at once, then each new one."""
        queue: asyncio.Queue[str] = asyncio.Queue(maxsize=2)
        self._listeners.add(queue)
        try:
            yield f"data: {self._encode()}\n\n"
            while True:
                try:
                    message = await asyncio.wait_for(queue.get(), 15.0)
                except TimeoutError:
                    yield ": keep-alive\n\n"  # a comment line: proxies keep the stream open
                    continue
                yield f"data: {message}\n\n"
        finally:
            self._listeners.discard(queue)
