"""A MAVLink connection URL as MAVSDK 4 takes it, checked before MAVSDK sees it: MAVSDK answers a bad
one with CONNECTION_URL_INVALID from deep inside `add_any_connection`, once the flight has started.

Taken: `udpin://HOST:PORT`, `udpout://HOST:PORT`, `tcpin://HOST:PORT`, `tcpout://HOST:PORT` and
`serial://DEVICE[:BAUD]` (MAVSDK's connection_url docs); the port in 1..65535.
"""

from __future__ import annotations

import re

_NETWORK = re.compile(r"(udpin|udpout|tcpin|tcpout)://([A-Za-z0-9.\-_]{1,253}|\[[0-9A-Fa-f:.]+\]):(\d{1,5})")
_SERIAL = re.compile(r"serial://(/[A-Za-z0-9_./\-]{1,200})(?::(\d{1,7}))?")


class ConnectionUrlError(ValueError):
    """A connection URL MAVSDK would refuse; the message names it and what is expected."""


def check_connection_url(url: str) -> str:
    """`url` as given, or ConnectionUrlError saying what a MAVSDK connection URL looks like."""
    network = _NETWORK.fullmatch(url)
    if network is not None:
        if not 1 <= int(network.group(3)) <= 65535:
            raise ConnectionUrlError(f"--connect {url!r}: the port must be in 1..65535")
        return url
    serial = _SERIAL.fullmatch(url)
    if serial is not None:
        if serial.group(2) is not None and not 1 <= int(serial.group(2)) <= 4_000_000:
            raise ConnectionUrlError(f"--connect {url!r}: the baud rate must be in 1..4000000")
        return url
    raise ConnectionUrlError(f"--connect {url[:100]!r}: expected udpin://HOST:PORT, udpout://HOST:PORT, "
                             "tcpin://HOST:PORT, tcpout://HOST:PORT or serial://DEVICE[:BAUD]")
