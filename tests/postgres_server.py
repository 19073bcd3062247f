"""A real, throwaway PostgreSQL for tests: `initdb` in a temp dir, `pg_ctl` on a free loopback port.

Used through the fixtures in tests/conftest.py (`postgres_server`, `postgres_url`). initdb refuses to
run as root, so as root (CI) the cluster belongs to the `postgres` user that Debian's package creates
and every server command runs through `runuser -u postgres`. Authentication is `trust` on loopback.
"""

from __future__ import annotations

import os
import pwd
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

BIN = Path("/usr/lib/postgresql/15/bin")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class PostgresServer:
    host = "127.0.0.1"

    def __init__(self) -> None:
        if not (BIN / "initdb").exists():
            raise RuntimeError(f"no {BIN / 'initdb'}: run scripts/setup (it installs Debian's postgresql)")
        self.as_root = os.geteuid() == 0
        self.user = "postgres" if self.as_root else pwd.getpwuid(os.geteuid()).pw_name
        # Not under pytest's tmp dir: as root that is private to root, and the server runs as postgres.
        self.directory = Path(tempfile.mkdtemp(prefix="ground-pg-"))
        self.data = self.directory / "data"
        self.log = self.directory / "postgres.log"
        self.port = _free_port()
        self._databases = 0
        if self.as_root:
            entry = pwd.getpwnam("postgres")
            os.chown(self.directory, entry.pw_uid, entry.pw_gid)

    def _run(self, *args: str, timeout: float = 60.0) -> None:
        command = [*(["runuser", "-u", "postgres", "--"] if self.as_root else []), *args]
        result = subprocess.run(command, capture_output=True, text=True, timeout=timeout, cwd=self.directory)
        if result.returncode != 0:
            log = self.log.read_text(errors="replace")[-2000:] if self.log.exists() else ""
            raise RuntimeError(f"{' '.join(args[:2])} failed ({result.returncode}):\n{result.stderr}\n{log}")

    def start(self) -> PostgresServer:
        if not self.data.exists():
            self._run(str(BIN / "initdb"), "-D", str(self.data), "-U", self.user, "--auth=trust",
                      "--encoding=UTF8", "--no-sync")
        options = f"-p {self.port} -c listen_addresses={self.host} -k {self.directory} -c fsync=on"
        self._run(str(BIN / "pg_ctl"), "-D", str(self.data), "-l", str(self.log), "-o", options, "-w",
                  "-t", "60", "start")
        return self

    def stop(self, mode: str = "fast") -> None:
        if (self.data / "postmaster.pid").exists():
            self._run(str(BIN / "pg_ctl"), "-D", str(self.data), "-m", mode, "-w", "stop")

    def cleanup(self) -> None:
        try:
            self.stop("immediate")
        finally:
            shutil.rmtree(self.directory, ignore_errors=True)

    def url(self, database: str = "postgres") -> str:
        return f"postgresql://{self.user}@{self.host}:{self.port}/{database}"

    def new_database(self) -> str:
        """A fresh, empty database on this server; its URL."""
        import psycopg

        self._databases += 1
        name = f"ground_test_{self._databases}_{int(time.time() * 1000) % 100000}"
        with psycopg.connect(self.url(), autocommit=True) as admin:
            admin.execute(f"CREATE DATABASE {name}")
        return self.url(name)
