"""The demo's broker: a mosquitto of its own on a loopback port when mosquitto is installed (the set-up
installs it), else the in-process amqtt broker (`embedded_broker`), which cannot keep up with a big
world (the campaign of issue 12: 16 779 packets drawn at 1000 nodes per cell, 9 800 published,
9 935 stored; mosquitto takes the same load without losing one).

mosquitto runs with a config written next to the demo's outputs: loopback only, anonymous (nothing
else listens there), in memory, and a queue per client long enough for a burst the collector takes a
few seconds to store (its default of 1 000 queued messages would drop the rest).
"""

from __future__ import annotations

import asyncio
import contextlib
import getpass
import logging
import shutil
import socket
import subprocess
from pathlib import Path
from typing import Protocol

from companion.iot.broker import BrokerAddress

log = logging.getLogger(__name__)

MOSQUITTO_PATHS = ("/usr/sbin/mosquitto", "/usr/local/sbin/mosquitto")
MAX_QUEUED_MESSAGES = 10_000_000
MAX_INFLIGHT_MESSAGES = 500
"""QoS 1 messages the broker sends ahead of the collector's acks: the size of its store batches."""


class DemoBroker(Protocol):
    @property
    def url(self) -> str: ...

    async def start(self) -> BrokerAddress: ...

    async def stop(self) -> None: ...


def mosquitto_path() -> str | None:
    for candidate in (*MOSQUITTO_PATHS, shutil.which("mosquitto")):
        if candidate and Path(candidate).is_file():
            return candidate
    return None


class LocalMosquitto:
    """A mosquitto process on 127.0.0.1:`port`, its config and log in `directory`."""

    def __init__(self, executable: str, port: int, directory: Path) -> None:
        self.executable = executable
        self.address = BrokerAddress("127.0.0.1", port)
        self.config = directory / "mosquitto.conf"
        self.log = directory / "mosquitto.log"
        self._process: asyncio.subprocess.Process | None = None

    @property
    def url(self) -> str:
        return self.address.url

    async def start(self, within_s: float = 10.0) -> BrokerAddress:
        self.config.write_text("\n".join([
            f"listener {self.address.port} {self.address.host}",
            "allow_anonymous true",
            "persistence false",
            f"max_queued_messages {MAX_QUEUED_MESSAGES}",
            "max_queued_bytes 0",
            f"max_inflight_messages {MAX_INFLIGHT_MESSAGES}",
            # As root mosquitto would switch to the user 'mosquitto', who may not write our log.
            f"user {getpass.getuser()}",
            f"log_dest file {self.log}",
            "log_type error",
            "log_type warning",
        ]) + "\n")
        self._process = await asyncio.create_subprocess_exec(
            self.executable, "-c", str(self.config), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        loop = asyncio.get_running_loop()
        deadline = loop.time() + within_s
        while not await asyncio.to_thread(_answers, self.address.host, self.address.port):
            if self._process.returncode is not None:
                raise RuntimeError(f"mosquitto exited with {self._process.returncode}; see {self.log}")
            if loop.time() > deadline:
                await self.stop()
                raise RuntimeError(f"mosquitto did not answer on port {self.address.port} "
                                   f"within {within_s} s")
            await asyncio.sleep(0.05)
        return self.address

    async def stop(self) -> None:
        process, self._process = self._process, None
        if process is None or process.returncode is not None:
            return
        process.terminate()
        try:
            await asyncio.wait_for(process.wait(), 10)
        except TimeoutError:
            process.kill()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(process.wait(), 5)


def _answers(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.2):
            return True
    except OSError:
        return False


def demo_broker(port: int, directory: Path) -> DemoBroker:
    """mosquitto when installed, else the embedded amqtt broker (said once: it may not keep up)."""
    executable = mosquitto_path()
    if executable is not None:
        return LocalMosquitto(executable, port, directory)
    log.warning("mosquitto is not installed (scripts/setup installs it): using the embedded amqtt broker, "
                "which loses packets past a few hundred per second")
    # amqtt takes ~0.4 s to import; `companion fly` never needs it.
    from companion.iot.embedded_broker import EmbeddedBroker

    return EmbeddedBroker(port)
