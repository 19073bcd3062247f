"""MAVLink 2 over UDP: the mock's end of a link, as system 1 component 1.

`udpout://HOST:PORT` sends to a listener (a companion on `udpin://0.0.0.0:PORT`) and takes its
replies on the same socket; `udpin://HOST:PORT` listens and answers whoever spoke last.

With a signing key (`--mavlink-key-file`), the link is MAVLink 2 signed as PX4 does it with
`MAV_SIGN_CFG` = 2, "always" (PX4: src/modules/mavlink/mavlink_sign_control.cpp): every message
sent is signed, and an incoming message without a valid signature is dropped, except the three PX4
always accepts unsigned (RADIO_STATUS, ADSB_VEHICLE, COLLISION). pymavlink checks the signature
and the timestamp (a replayed message is older than the stream's last one and is refused).
"""

from __future__ import annotations

import asyncio
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
# MAVLINK20 must be set before pymavlink is imported.
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["COMPONENT_ID", "SYSTEM_ID", "Link", "LinkAddress", "mavlink"]

log = logging.getLogger(__name__)

SYSTEM_ID = 1
COMPONENT_ID = 1
SIGNING_EPOCH_S = 1420070400  # MAVLink signing timestamps count 10 µs units from 2015-01-01
ACCEPTED_UNSIGNED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE,
                               mavlink.MAVLINK_MSG_ID_COLLISION})


@dataclass(frozen=True)
class LinkAddress:
    listen: bool
    host: str
    port: int

    @classmethod
    def parse(cls, url: str) -> LinkAddress:
        """`udpout://127.0.0.1:14540`, `udpout:127.0.0.1:14540`, `udpin://0.0.0.0:14550`."""
        scheme, sep, rest = url.partition(":")
        rest = rest.removeprefix("//")
        host, _, port = rest.rpartition(":")
        if not sep or scheme not in ("udpout", "udpin") or not host or not port.isdigit():
            raise ValueError(f"--connect {url!r}: expected udpout://HOST:PORT or udpin://HOST:PORT")
        if not 1 <= int(port) <= 65535 or len(port) > 5:
            raise ValueError(f"--connect {url!r}: the port must be in 1..65535")
        if any(c.isspace() or not c.isprintable() for c in host) or len(host) > 253:
            raise ValueError(f"--connect {url!r}: {host!r} is not a host name or address")
        return cls(scheme == "udpin", host, int(port))


MessageHandler = Callable[["Link", Any], None]


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, link: Link) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self.link.received(data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:
        # ICMP port-unreachable while nobody listens yet: normal before the companion starts.
        log.debug("link error: %s", exc)


class Link:
    """One UDP MAVLink endpoint; `handler(link, msg)` gets every good message received."""

    def __init__(self, address: LinkAddress, handler: MessageHandler, signing_key: bytes | None = None,
                 link_id: int = 0) -> None:
        self.address = address
        self.handler = handler
        self.peer: tuple[str, int] | None = None if address.listen else (address.host, address.port)
        self.transport: asyncio.DatagramTransport | None = None
        self.mav = mavlink.MAVLink(self, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        # Bad bytes become MAVLink_bad_data instead of an exception.
        self.mav.robust_parsing = True
        if signing_key is not None:
            signing = self.mav.signing
            signing.secret_key = signing_key
            signing.sign_outgoing = True
            signing.link_id = link_id
            signing.timestamp = int((max(time.time(), SIGNING_EPOCH_S) - SIGNING_EPOCH_S) * 100_000)
            signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in ACCEPTED_UNSIGNED
        self.down = False
        self.sent = 0
        self.received_count = 0
        self.bad_count = 0

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        local = (self.address.host, self.address.port) if self.address.listen else ("0.0.0.0", 0)
        transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), local_addr=local)
        self.transport = transport

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()

    # pymavlink calls write() with each packed message.
    def write(self, buf: bytes) -> None:
        if self.down or self.transport is None or self.peer is None:
            return
        self.transport.sendto(buf, self.peer)
        self.sent += 1

    def send(self, msg: Any) -> None:
        self.mav.send(msg)

    def _forget_partial_message(self) -> None:
        """A MAVLink message never spans two UDP datagrams: what a datagram left unfinished (a header
        claiming 255 bytes, say) is garbage, and must not swallow the next datagram's messages."""
        mav = self.mav
        if mav.buf_len() > 0:
            self.bad_count += 1
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    @property
    def refused_unsigned(self) -> int:
        """Messages dropped for a missing or bad signature (0 on an unsigned link)."""
        return int(self.mav.signing.reject_count) if self.mav.signing.secret_key is not None else 0

    def received(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.down:
            return
        self._forget_partial_message()
        try:
            messages = self.mav.parse_buffer(data) or []
        except Exception as exc:  # a peer's garbage must never stop the vehicle
            self.bad_count += 1
            log.warning("unparsable datagram from %s:%d (%s)", addr[0], addr[1], exc)
            return
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                self.bad_count += 1
                continue
            # A listening link answers whoever last sent a good (on a signed link: signed) message,
            # so that a stranger's datagram cannot turn the vehicle's telemetry towards itself.
            if self.address.listen:
                self.peer = addr
            self.received_count += 1
            try:
                self.handler(self, msg)
            except Exception:
                log.exception("error handling %s; ignored", msg.get_type())
