"""A real mosquitto broker for tests: started on a free loopback port, stoppable and restartable.

Used through the fixtures in tests/conftest.py (`mosquitto`, `mosquitto_factory`). A test that needs
queued QoS 1 messages to survive a broker restart asks for `persistence=True`: mosquitto then writes
its in-memory database (sessions, subscriptions, queued messages) to a file in the test's tmp dir on
SIGTERM and reads it back on start. A test of the locked-down link passes `security=`
(tests/mqtt_security.py): no anonymous clients, a password file, the project's ACL, TLS.
"""

from __future__ import annotations

import getpass
import signal
import socket
import subprocess
import time
from pathlib import Path

from mqtt_security import BrokerSecurity

from companion.ports import free_port

MOSQUITTO = "/usr/sbin/mosquitto"


def port_answers(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.2):
            return True
    except OSError:
        return False


class MosquittoBroker:
    """One mosquitto process (at a time) on a fixed port, with its own config file and log."""

    host = "127.0.0.1"

    def __init__(self, directory: Path, *, persistence: bool = False, port: int | None = None,
                 security: BrokerSecurity | None = None, extra: list[str] | None = None) -> None:
        self.directory = directory
        self.port = port if port is not None else free_port("tcp")
        self.persistence = persistence
        self.security = security
        self.config = directory / "mosquitto.conf"
        self.log = directory / "mosquitto.log"
        self._process: subprocess.Popen[bytes] | None = None
        lines = [
            f"listener {self.port} {self.host}",
            *(security.config_lines() if security is not None else ["allow_anonymous true"]),
            f"persistence {'true' if persistence else 'false'}",
            # Run as ourselves: as root, mosquitto would drop to user 'mosquitto', which cannot
            # write the persistence file in the test's tmp dir.
            f"user {getpass.getuser()}",
            "log_dest stdout",
            "log_type all",
        ]
        if persistence:
            lines += [f"persistence_location {directory}/", "persistence_file mosquitto.db"]
        lines += extra or []  # more of mosquitto.conf, e.g. a ground station's queue limits
        self.config.write_text("\n".join(lines) + "\n")

    @property
    def url(self) -> str:
        """The anonymous plain URL (a broker with `security` wants `secure_url(user)`)."""
        return f"mqtt://{self.host}:{self.port}"

    def secure_url(self, user: str | None, **options: object) -> str:
        assert self.security is not None, "a broker without security= has no accounts"
        return self.security.url(self.port, user, **options)  # type: ignore[arg-type]

    @property
    def running(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def start(self, timeout: float = 10.0) -> None:
        if self.running:
            raise RuntimeError(f"mosquitto on port {self.port} is already running")
        log = self.log.open("ab")
        self._process = subprocess.Popen(
            [MOSQUITTO, "-c", str(self.config)], stdout=log, stderr=subprocess.STDOUT
        )
        log.close()
        deadline = time.monotonic() + timeout
        while not port_answers(self.host, self.port):
            if self._process.poll() is not None:
                raise RuntimeError(f"mosquitto exited with {self._process.returncode}; see {self.log}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"mosquitto did not answer on port {self.port} within {timeout} s")
            time.sleep(0.05)

    def stop(self, timeout: float = 10.0) -> None:
        """SIGTERM: a clean shutdown that saves the persistence file when persistence is on."""
        if self._process is None:
            return
        if self._process.poll() is None:
            self._process.terminate()
            try:
                self._process.wait(timeout)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        self._process = None

    def kill(self) -> None:
        """SIGKILL: the broker dies without saving anything."""
        if self._process is not None:
            self._process.kill()
            self._process.wait()
            self._process = None

    def pause(self) -> None:
        """SIGSTOP: the broker's sockets stay open but it answers nothing (no CONNACK, no PUBACK)."""
        if self._process is not None:
            self._process.send_signal(signal.SIGSTOP)

    def resume(self) -> None:
        if self._process is not None:
            self._process.send_signal(signal.SIGCONT)

    def restart(self) -> None:
        self.stop()
        self.start()
