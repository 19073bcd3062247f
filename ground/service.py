"""`ground serve`: the ingest, the live view and the web server, in one asyncio loop."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import socket
from collections.abc import Iterator
from dataclasses import dataclass

import uvicorn

from ground.broker import BrokerAddress
from ground.db.database import Database, Stored, open_database
from ground.db.url import DatabaseUrl
from ground.fleet import Fleet
from ground.ingest import DEFAULT_CLIENT_ID, Ingest
from ground.plan import Plan
from ground.web.app import make_app
from ground.web.live import LiveFeed

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class ServeConfig:
    broker: BrokerAddress
    database: DatabaseUrl
    http_host: str
    http_port: int
    default_plan: Plan
    client_id: str = DEFAULT_CLIENT_ID
    share: str | None = None


class _Server(uvicorn.Server):
    """uvicorn, leaving the signals to `serve` (which stops the ingest too)."""

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        yield


def listen(host: str, port: int) -> socket.socket:
    """The dashboard's listening socket (OSError if the address is taken or not ours)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    sock.listen(128)
    return sock


async def serve(config: ServeConfig, writer: Database, sock: socket.socket) -> None:
    """Run until SIGINT or SIGTERM. `writer` is migrated already; `sock` listens already."""
    reader = await asyncio.to_thread(open_database, config.database)
    fleet = await asyncio.to_thread(Fleet.load, reader, config.default_plan)
    live = LiveFeed(fleet.snapshot)

    def stored(outcome: Stored) -> None:
        fleet.apply(outcome.new)
        fleet.duplicates += outcome.duplicates
        fleet.quarantined += outcome.quarantined
        live.changed()

    ingest = Ingest(lambda: open_database(config.database), config.broker, client_id=config.client_id,
                    share=config.share, on_stored=stored)
    ingest.database = writer
    app = make_app(live, reader, config.default_plan)
    server = _Server(uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off"))
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    tasks = [asyncio.create_task(ingest.run(), name="ingest"),
             asyncio.create_task(live.run(), name="live"),
             asyncio.create_task(server.serve(sockets=[sock]), name="http")]
    try:
        waiting = asyncio.create_task(stop.wait())
        done, _ = await asyncio.wait([waiting, *tasks], return_when=asyncio.FIRST_COMPLETED)
        for task in done:
            if task is not waiting and not task.cancelled() and task.exception() is not None:
                LOG.error("ground: %s stopped: %s", task.get_name(), task.exception())
        waiting.cancel()
    finally:
        server.should_exit = True
        for task in tasks[:2]:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await asyncio.to_thread(reader.close)
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
