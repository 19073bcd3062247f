"""Waiting in asyncio tests: on a condition, polled, never on a fixed time.

Imported as `from waiting import wait_for` (tests/ is on sys.path, as for `mqtt_broker`).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

POLL_S = 0.02


async def wait_for(condition: Callable[[], bool], within_s: float) -> bool:
    """Poll `condition` until it holds (True) or `within_s` have passed (False): the test asserts."""
    loop = asyncio.get_running_loop()
    end = loop.time() + within_s
    while not condition():
        if loop.time() > end:
            return False
        await asyncio.sleep(POLL_S)
    return True
