"""A free loopback port, for whatever the companion (the demo, the embedded broker) or a test binds."""

from __future__ import annotations

import socket
from typing import Literal

_handed_out: set[tuple[str, int]] = set()


def free_port(kind: Literal["tcp", "udp"] = "udp", host: str = "127.0.0.1") -> int:
    """A port on `host` that nothing is bound to right now, and never handed out before here.

    The kernel may offer a port again as soon as the probe closes it; two probes in a row (two links
    of one test, a broker and a MAVLink link) must not get the same one before either is bound.
    """
    family = socket.SOCK_DGRAM if kind == "udp" else socket.SOCK_STREAM
    while True:
        with socket.socket(socket.AF_INET, family) as probe:
            probe.bind((host, 0))
            port = int(probe.getsockname()[1])
        if (kind, port) not in _handed_out:
            _handed_out.add((kind, port))
            return port
