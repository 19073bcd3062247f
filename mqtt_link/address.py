"""An MQTT broker's address with its security: `mqtt[s]://[user[:password]@]host[:port][?options]`.

Options (the URL's query), so that every client (collector, reporter, forwarder, the mock's nodes)
takes its whole link in one argument:

- `username=NAME` (or `user@` in the URL), `password_file=FILE` (first line; or `:password@` in the
  URL, or the environment variable `FASTORSLOW_MQTT_PASSWORD` when a username is given alone);
- with `mqtts://`: `ca=FILE` (the broker's CA; default: the system's), `cert=FILE` and `key=FILE`
  (a client certificate), `insecure=1` only to skip the host name check (never the chain).

A password never appears in `url` (what logs and records print) nor in `repr`.
"""

from __future__ import annotations

import os
import re
import ssl
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl, unquote, urlsplit

DEFAULT_PORTS = {"mqtt": 1883, "tcp": 1883, "mqtts": 8883, "ssl": 8883}
PASSWORD_ENV = "FASTORSLOW_MQTT_PASSWORD"
_OPTIONS = {"username", "password_file", "ca", "cert", "key", "insecure"}
_HOST = re.compile(r"[A-Za-z0-9.\-_:\[\]]{1,253}")
MAX_PASSWORD_FILE_BYTES = 4096


class BrokerUrlError(ValueError):
    """An MQTT URL that cannot be used; the message names the URL (password hidden) and what is wrong."""


def redacted(url: str) -> str:
    """`url` with any password replaced by `***` (for messages about a URL that did not parse)."""
    return re.sub(r"(://[^:/@?#]*):[^@/?#]*@", r"\1:***@", url)


@dataclass(frozen=True)
class BrokerAddress:
    """Where a broker listens and how to prove who we are to it."""

    host: str
    port: int
    tls: bool = False
    username: str | None = None
    password: str | None = field(default=None, repr=False)
    ca: Path | None = None
    cert: Path | None = None
    key: Path | None = None
    insecure: bool = False

    @classmethod
    def parse(cls, url: str, environ: dict[str, str] | None = None) -> BrokerAddress:
        """The address in `url`, or BrokerUrlError naming what is wrong (files are checked, not read)."""
        shown = redacted(url)
        env = os.environ if environ is None else environ
        if not url or any(c.isspace() or not c.isprintable() for c in url):
            raise BrokerUrlError(f"MQTT URL {shown!r}: empty, or holds spaces or control characters")
        parts = urlsplit(url if "://" in url else f"mqtt://{url}")
        scheme = parts.scheme.lower()
        if scheme not in DEFAULT_PORTS:
            raise BrokerUrlError(f"MQTT URL {shown!r}: scheme {parts.scheme!r} is not one of "
                                 f"{sorted(DEFAULT_PORTS)} (expected mqtt://HOST[:PORT] or mqtts://…)")
        if not parts.hostname or not _HOST.fullmatch(parts.hostname):
            raise BrokerUrlError(f"MQTT URL {shown!r}: no host, or not a host name (expected mqtt://HOST[:PORT])")
        try:
            port = parts.port
        except ValueError:
            raise BrokerUrlError(f"MQTT URL {shown!r}: the port is not a number in 1..65535") from None
        if port == 0:
            raise BrokerUrlError(f"MQTT URL {shown!r}: the port is not a number in 1..65535")
        if parts.path not in ("", "/") or parts.fragment:
            raise BrokerUrlError(f"MQTT URL {shown!r}: a path or fragment is not supported")
        try:
            query = parse_qsl(parts.query, keep_blank_values=True, strict_parsing=bool(parts.query))
        except ValueError:
            raise BrokerUrlError(f"MQTT URL {shown!r}: the options after '?' are not NAME=VALUE&…") from None
        options: dict[str, str] = {}
        for name, value in query:
            if name not in _OPTIONS:
                raise BrokerUrlError(f"MQTT URL {shown!r}: unknown option {name!r} "
                                     f"(expected {', '.join(sorted(_OPTIONS))})")
            if name in options:
                raise BrokerUrlError(f"MQTT URL {shown!r}: option {name!r} given twice")
            options[name] = value
        tls = scheme in ("mqtts", "ssl")
        if not tls and {"ca", "cert", "key", "insecure"} & set(options):
            raise BrokerUrlError(f"MQTT URL {shown!r}: ca, cert, key and insecure need mqtts://")
        if ("cert" in options) != ("key" in options):
            raise BrokerUrlError(f"MQTT URL {shown!r}: a client certificate needs both cert= and key=")
        username = unquote(parts.username) if parts.username else options.get("username") or None
        if parts.username and "username" in options:
            raise BrokerUrlError(f"MQTT URL {shown!r}: the username is given twice")
        password = unquote(parts.password) if parts.password is not None else None
        if "password_file" in options:
            if password is not None:
                raise BrokerUrlError(f"MQTT URL {shown!r}: the password is given twice")
            password = _read_password(Path(options["password_file"]), shown)
        if password is None and username is not None:
            password = env.get(PASSWORD_ENV)
        if password is not None and username is None:
            raise BrokerUrlError(f"MQTT URL {shown!r}: a password needs a username")
        files = {name: _existing(Path(options[name]), name, shown) for name in ("ca", "cert", "key")
                 if name in options}
        insecure = options.get("insecure", "0")
        if insecure not in ("0", "1"):
            raise BrokerUrlError(f"MQTT URL {shown!r}: insecure must be 0 or 1")
        address = cls(parts.hostname, port or DEFAULT_PORTS[scheme], tls, username, password,
                      files.get("ca"), files.get("cert"), files.get("key"), insecure == "1")
        if tls:
            address.tls_context()  # a bad certificate file is an error now, not at the first connection
        return address

    @property
    def url(self) -> str:
        """The address as it may be printed: scheme, user, host and port; never the password."""
        user = f"{self.username}@" if self.username else ""
        return f"{'mqtts' if self.tls else 'mqtt'}://{user}{self.host}:{self.port}"

    def __str__(self) -> str:
        return self.url

    def tls_context(self) -> ssl.SSLContext | None:
        """The TLS context of an mqtts:// address (None for mqtt://); BrokerUrlError if a file is bad."""
        if not self.tls:
            return None
        try:
            context = ssl.create_default_context(cafile=str(self.ca) if self.ca else None)
            if self.cert is not None and self.key is not None:
                context.load_cert_chain(str(self.cert), str(self.key))
        except (ssl.SSLError, OSError, ValueError) as exc:
            raise BrokerUrlError(f"MQTT URL {self.url!r}: the TLS files cannot be used ({exc})") from None
        if self.insecure:
            context.check_hostname = False
        return context

    def client_options(self) -> dict[str, Any]:
        """Keyword arguments for `aiomqtt.Client`: credentials and TLS."""
        return {"username": self.username, "password": self.password, "tls_context": self.tls_context()}


def _existing(path: Path, name: str, shown: str) -> Path:
    if not path.is_file():
        raise BrokerUrlError(f"MQTT URL {shown!r}: {name}={path}: no such file")
    return path


def _read_password(path: Path, shown: str) -> str:
    try:
        with path.open("rb") as f:
            data = f.read(MAX_PASSWORD_FILE_BYTES + 1)
    except OSError as exc:
        raise BrokerUrlError(f"MQTT URL {shown!r}: password_file={path}: {exc.strerror}") from None
    if len(data) > MAX_PASSWORD_FILE_BYTES:
        raise BrokerUrlError(f"MQTT URL {shown!r}: password_file={path}: larger than a password")
    try:
        lines = data.decode("utf-8").splitlines()
    except UnicodeDecodeError:
        raise BrokerUrlError(f"MQTT URL {shown!r}: password_file={path}: not UTF-8 text") from None
    if not lines or not lines[0]:
        raise BrokerUrlError(f"MQTT URL {shown!r}: password_file={path}: empty")
    return lines[0]
