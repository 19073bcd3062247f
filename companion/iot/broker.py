"""What every MQTT client of the companion shares: the broker's address, the reconnect backoff, the client.

The address (credentials and TLS included) is `mqtt_link.BrokerAddress`, the one the mock's nodes
use too (docs/mqtt-security.md); the backoff is `mqtt_link.Backoff`, the ground's too.

The collector, the forwarder and the reporter each keep one connection of their own and reconnect it
on their own, so that a broker outage seen by one never stalls the others or the flight.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Awaitable, Callable, Coroutine
from typing import Any

import aiomqtt

from mqtt_link import Backoff, BrokerAddress, BrokerUrlError

__all__ = ["Backoff", "BrokerAddress", "BrokerUrlError", "RunningTask", "make_client", "reconnecting",
           "settle", "until_disconnected"]

def make_client(
    broker: BrokerAddress,
    *,
    identifier: str,
    persistent_session: bool,
    will: aiomqtt.Will | None = None,
    keepalive: int = 10,
    timeout: float = 5.0,
) -> aiomqtt.Client:
    """An aiomqtt client speaking MQTT 3.1.1 (what mosquitto and the embedded amqtt broker both take).

    `persistent_session` (clean_session=False with a fixed identifier) makes the broker keep the
    subscriptions and queue QoS 1 messages while this client is away, and resend the ones it has not
    acknowledged when it comes back.
    """
    return aiomqtt.Client(
        broker.host,
        broker.port,
        identifier=identifier,
        protocol=aiomqtt.ProtocolVersion.V311,
        clean_session=not persistent_session,
        will=will,
        keepalive=keepalive,
        timeout=timeout,
        **broker.client_options(),  # username, password, TLS context
    )


async def until_disconnected(client: aiomqtt.Client) -> None:
    """Return when the connection of `client` ends (raising the reason, if it was not a clean end).

    aiomqtt 2.5 notices a dropped link only inside its own calls; a client that waits on something of
    its own (the reporter waits for reports to send) watches this instead, so it learns of the drop.
    """
    await asyncio.shield(client._disconnected)


def settle(client: aiomqtt.Client) -> None:
    """Retrieve the error of a connection that ended, so asyncio does not log it as never retrieved.

    aiomqtt keeps the reason of an unexpected disconnection in a future that nobody awaits once the
    caller has already left `async with client` because of it; we have handled it by reconnecting.
    """
    ended = client._disconnected
    if ended.done() and not ended.cancelled():
        ended.exception()


async def reconnecting(
    who: str,
    broker: BrokerAddress,
    backoff: Backoff,
    new_client: Callable[[], aiomqtt.Client],
    session: Callable[[aiomqtt.Client], Awaitable[bool]],
    *,
    log: logging.Logger,
    on_drop: Callable[[], None] = lambda: None,
    give_up: Callable[[], bool] = lambda: False,
) -> None:
    """Run `session` on a connection of its own, and again on a new one after a backoff whenever the
    connection ends, until `session` returns True (done) or, after a drop, `give_up()` says so.

    `session` runs inside `async with client` and resets the backoff once its connection works;
    whatever it raises ends only the connection, never the caller: the flight goes on.
    """
    while True:
        client = new_client()
        try:
            async with client:
                if await session(client):
                    return
        except aiomqtt.MqttError as error:
            log.warning("%s: broker %s: %s", who, broker.url, error)
        except Exception:
            log.exception("%s: connection dropped after an unexpected error", who)
        finally:
            on_drop()
            settle(client)
        if give_up():
            return
        await asyncio.sleep(backoff.delay())


class RunningTask:
    """A client's connection loop in a task of its own (the collector's, the forwarder's): kept here,
    so that it is not garbage-collected, started once, and cancelled and awaited on `stop()`."""

    def __init__(self, run: Callable[[], Coroutine[Any, Any, None]], name: str) -> None:
        self._run = run
        self.name = name
        self._task: asyncio.Task[None] | None = None

    def start(self) -> asyncio.Task[None]:
        """Start the loop inside the running event loop, unless it runs already."""
        if self._task is None or self._task.done():
            self._task = asyncio.create_task(self._run(), name=self.name)
        return self._task

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
