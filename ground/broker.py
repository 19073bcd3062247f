"""The ground's MQTT broker address (MQTT 3.1.1, as the companions speak); its reconnect backoff is
`mqtt_link.Backoff`, the companion's."""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import urlsplit

from mqtt_link import Backoff

__all__ = ["DEFAULT_PORTS", "Backoff", "BrokerAddress", "BrokerUrlError"]

DEFAULT_PORTS = {"mqtt": 1883, "tcp": 1883, "mqtts": 8883, "ssl": 8883}


class BrokerUrlError(ValueError):
    """An MQTT URL the ground cannot use; the message names the URL and what is wrong."""


@dataclass(frozen=True)
class BrokerAddress:
    host: str
    port: int
    tls: bool = False

    @classmethod
    def parse(cls, url: str) -> BrokerAddress:
        parts = urlsplit(url if "://" in url else f"mqtt://{url}")
        if parts.scheme not in DEFAULT_PORTS:
            raise BrokerUrlError(f"MQTT URL {url!r}: scheme {parts.scheme!r} is not one of "
                                 f"{sorted(DEFAULT_PORTS)}")
        if not parts.hostname:
            raise BrokerUrlError(f"MQTT URL {url!r}: no host (expected mqtt://host:port)")
        try:
            port = parts.port or DEFAULT_PORTS[parts.scheme]
        except ValueError as error:
            raise BrokerUrlError(f"MQTT URL {url!r}: {error}") from None
        if parts.path not in ("", "/") or parts.query:
            raise BrokerUrlError(f"MQTT URL {url!r}: a path or query is not supported")
        return cls(parts.hostname, port, tls=parts.scheme in ("mqtts", "ssl"))

    @property
    def url(self) -> str:
        return f"{'mqtts' if self.tls else 'mqtt'}://{self.host}:{self.port}"
