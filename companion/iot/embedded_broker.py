"""An MQTT broker inside the companion's process, for `companion demo` when no broker URL is given.

amqtt 0.12 (pure-Python asyncio, MQTT 3.1.1 only: every client must speak 3.1.1, which the
companion's clients and the mock's do). Its plugins are named in the config, so amqtt does not fall
back to its deprecated entry-point loading: one plugin only, `LoopbackAccess` below (no $SYS publisher,
no packet logging). It listens on loopback only and keeps its state in memory: a broker for one
demonstration run, not a replacement for mosquitto on a vehicle.

Why not amqtt's own AnonymousAuthPlugin: it marks every session it lets in as anonymous, and amqtt
keeps neither subscriptions nor queued QoS 1 messages for anonymous sessions, whatever their
clean_session flag. The collector's persistent session is what carries packets across its own
reconnections, so the embedded broker lets every loopback client in as a client of its own.
"""

from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass
from typing import Any

from amqtt.broker import Broker
from amqtt.plugins.base import BaseAuthPlugin
from amqtt.session import Session

from companion.iot.broker import BrokerAddress


class LoopbackAccess(BaseAuthPlugin):  # type: ignore[misc]  # amqtt ships no type information
    """Lets every client in, without marking it anonymous (so clean_session=False sessions persist)."""

    @dataclass
    class Config:
        """No options: the broker listens on loopback only."""

    async def authenticate(self, *, session: Session) -> bool:
        return True


PLUGINS: dict[str, dict[str, Any]] = {f"{__name__}.LoopbackAccess": {}}


def broker_config(host: str, port: int) -> dict[str, Any]:
    return {
        "listeners": {"default": {"type": "tcp", "bind": f"{host}:{port}", "max_connections": 64}},
        "plugins": PLUGINS,
    }


class EmbeddedBroker:
    """`async with EmbeddedBroker(port) as broker:` … `broker.url` … (stopped on the way out)."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.address = BrokerAddress(host, port)
        self._broker: Broker | None = None

    @property
    def url(self) -> str:
        return self.address.url

    async def start(self) -> BrokerAddress:
        # amqtt logs every connection at INFO; the demo's output is about the flight.
        logging.getLogger("amqtt").setLevel(logging.WARNING)
        broker = Broker(broker_config(self.address.host, self.address.port))
        await broker.start()
        self._broker = broker
        return self.address

    async def stop(self) -> None:
        if self._broker is not None:
            broker, self._broker = self._broker, None
            with contextlib.suppress(Exception):  # a broker that fails to stop cleanly is gone all the same
                await broker.shutdown()

    async def __aenter__(self) -> EmbeddedBroker:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()
