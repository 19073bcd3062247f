"""Credentials and certificates for a locked-down test broker, made fresh by each test's fixture.

`BrokerSecurity.make(directory, users)` writes a mosquitto password file (`mosquitto_passwd`), a CA
and a broker certificate for 127.0.0.1/localhost and a client certificate (`openssl`), and points at
the project's documented ACL (config/mosquitto/acl). `MosquittoBroker(..., security=...)` runs with
`allow_anonymous false`, that password file, that ACL and a TLS listener.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

ACL = Path(__file__).resolve().parent.parent / "config" / "mosquitto" / "acl"
MOSQUITTO_PASSWD = "/usr/bin/mosquitto_passwd"
OPENSSL = "/usr/bin/openssl"

# Accounts of the documented ACL: a companion named after its UAV id, the nodes, the ground.
DEFAULT_USERS = {"uav1": "uav1-secret", "nodes": "nodes-secret", "ground": "ground-secret",
                 "uav2": "uav2-secret"}


def _run(*command: str) -> None:
    subprocess.run(command, check=True, capture_output=True, timeout=60)


def _certificate(directory: Path, name: str, subject: str, ca: tuple[Path, Path], extensions: str) -> None:
    key, csr, crt = (directory / f"{name}.{suffix}" for suffix in ("key", "csr", "crt"))
    _run(OPENSSL, "req", "-new", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
         "-keyout", str(key), "-out", str(csr), "-subj", subject)
    ext = directory / f"{name}.ext"
    ext.write_text(extensions + "\n")
    _run(OPENSSL, "x509", "-req", "-in", str(csr), "-CA", str(ca[0]), "-CAkey", str(ca[1]), "-CAcreateserial",
         "-out", str(crt), "-days", "2", "-extfile", str(ext))


@dataclass(frozen=True)
class BrokerSecurity:
    directory: Path
    users: dict[str, str]
    password_file: Path
    acl: Path
    ca: Path
    broker_cert: Path
    broker_key: Path
    client_cert: Path
    client_key: Path
    require_certificate: bool = False

    @classmethod
    def make(cls, directory: Path, users: dict[str, str] | None = None, *,
             require_certificate: bool = False) -> BrokerSecurity:
        directory.mkdir(parents=True, exist_ok=True)
        accounts = dict(DEFAULT_USERS if users is None else users)
        password_file = directory / "passwd"
        for i, (user, password) in enumerate(accounts.items()):
            _run(MOSQUITTO_PASSWD, "-b", *(["-c"] if i == 0 else []), str(password_file), user, password)
        ca, ca_key = directory / "ca.crt", directory / "ca.key"
        _run(OPENSSL, "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
             "-keyout", str(ca_key), "-out", str(ca), "-days", "2", "-subj", "/CN=fast-or-slow test CA")
        _certificate(directory, "broker", "/CN=localhost", (ca, ca_key),
                     "subjectAltName=IP:127.0.0.1,DNS:localhost\nextendedKeyUsage=serverAuth")
        _certificate(directory, "client", "/CN=uav1", (ca, ca_key), "extendedKeyUsage=clientAuth")
        return cls(directory, accounts, password_file, ACL, ca, directory / "broker.crt",
                   directory / "broker.key", directory / "client.crt", directory / "client.key",
                   require_certificate)

    def config_lines(self) -> list[str]:
        lines = ["allow_anonymous false", f"password_file {self.password_file}", f"acl_file {self.acl}",
                 f"cafile {self.ca}", f"certfile {self.broker_cert}", f"keyfile {self.broker_key}"]
        if self.require_certificate:
            lines.append("require_certificate true")
        return lines

    def url(self, port: int, user: str | None, *, password: str | None = None, client_cert: bool = False,
            host: str = "127.0.0.1") -> str:
        """`mqtts://user:password@host:port?ca=...` for one of the accounts (password: its own)."""
        secret = self.users.get(user or "", "") if password is None else password
        credentials = f"{quote(user, safe='')}:{quote(secret, safe='')}@" if user else ""
        options = f"ca={self.ca}"
        if client_cert:
            options += f"&cert={self.client_cert}&key={self.client_key}"
        return f"mqtts://{credentials}{host}:{port}?{options}"
