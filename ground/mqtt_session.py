"""A lean MQTT 3.1.1 subscriber for the ground's ingest: persistent session, QoS 1, acks sent by us.

Why not aiomqtt here (the companion uses it): aiomqtt 2.5 has no manual acknowledgement (its 3.0
alpha adds one, MQTT 5 only), and paho-mqtt underneath, which has one, reads each packet with
several small socket reads and hands each message through the event loop on its own: about 200 µs a
message on this machine, 5 000 messages/s at most before any database work. The ground needs four
times that. This session reads the socket in large chunks, splits the PUBLISH packets out of the
buffer, decodes each one as it arrives (so decoding overlaps the previous batch's commit), and acks a
whole batch with one write once the caller says it is committed.

It speaks exactly what the ingest needs: CONNECT (clean_session=0, no will, no credentials), SUBSCRIBE,
PUBLISH in (QoS 0 and 1), PUBACK out, PINGREQ/PINGRESP, DISCONNECT. Anything it does not expect
ends the connection (the ingest reconnects; the broker resends what was not acked).
"""

from __future__ import annotations

import asyncio
import contextlib
import ssl
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

from ground.broker import BrokerAddress

T = TypeVar("T")
CONNACK_REASONS = {1: "unacceptable protocol version", 2: "client id rejected", 3: "server unavailable",
                   4: "bad user name or password", 5: "not authorized"}
READ_CHUNK = 256 * 1024


class MqttSessionError(ConnectionError):
    """The connection to the broker ended or the broker said something unexpected."""


@dataclass(frozen=True)
class Delivery(Generic[T]):
    """One PUBLISH from the broker, decoded; `packet_id` is what the PUBACK names (QoS 1)."""

    qos: int
    packet_id: int
    item: T


def _string(text: str) -> bytes:
    data = text.encode()
    return struct.pack("!H", len(data)) + data


def _packet(kind: int, body: bytes) -> bytes:
    length = len(body)
    header = bytearray([kind])
    while True:
        byte, length = length % 128, length // 128
        header.append(byte | (0x80 if length else 0))
        if not length:
            return bytes(header) + body


class MqttSession(Generic[T]):
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                 decode: Callable[[str, bytes], T], keepalive: int, max_waiting: int) -> None:
        self._reader = reader
        self._writer = writer
        self._decode = decode
        self.keepalive = keepalive
        self.max_waiting = max_waiting
        self._waiting: list[Delivery[T]] = []
        self._arrived = asyncio.Event()
        self._room = asyncio.Event()
        self._room.set()
        self._suback: dict[int, asyncio.Future[bytes]] = {}
        self._next_id = 0
        self._ended: BaseException | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self.session_present = False

    @classmethod
    async def connect(cls, broker: BrokerAddress, client_id: str, decode: Callable[[str, bytes], T], *,
                      keepalive: int = 10, timeout_s: float = 5.0, max_waiting: int = 20_000
                      ) -> MqttSession[T]:
        """Connect with a persistent session (clean_session=0): the broker keeps our subscriptions and
        queues QoS 1 messages for us while we are away, and resends those we never acked."""
        context = ssl.create_default_context() if broker.tls else None
        try:
            opening = asyncio.open_connection(broker.host, broker.port, ssl=context, limit=2 * READ_CHUNK)
            reader, writer = await asyncio.wait_for(opening, timeout_s)
        except (OSError, TimeoutError) as error:
            raise MqttSessionError(f"cannot connect to {broker.url}: {error or 'timed out'}") from None
        session = cls(reader, writer, decode, keepalive, max_waiting)
        try:
            body = _string("MQTT") + bytes([4, 0x00]) + struct.pack("!H", keepalive) + _string(client_id)
            writer.write(_packet(0x10, body))
            header = await asyncio.wait_for(reader.readexactly(4), timeout_s)
        except (OSError, TimeoutError, asyncio.IncompleteReadError) as error:
            writer.close()
            raise MqttSessionError(f"{broker.url}: no CONNACK ({error or 'timed out'})") from None
        if header[0] != 0x20 or header[1] != 2:
            writer.close()
            raise MqttSessionError(f"{broker.url}: expected a CONNACK, got packet type {header[0] >> 4}")
        if header[3] != 0:
            writer.close()
            reason = CONNACK_REASONS.get(header[3], f"code {header[3]}")
            raise MqttSessionError(f"{broker.url}: connection refused ({reason})")
        session.session_present = bool(header[2] & 1)
        session._tasks = [asyncio.create_task(session._read(), name="mqtt-read"),
                          asyncio.create_task(session._ping(), name="mqtt-ping")]
        return session

    async def subscribe(self, topics: list[tuple[str, int]], timeout_s: float = 10.0) -> list[int]:
        """Subscribe; the QoS the broker granted each topic (MqttSessionError if it refused one)."""
        self._next_id = self._next_id % 65535 + 1
        packet_id = self._next_id
        future: asyncio.Future[bytes] = asyncio.get_running_loop().create_future()
        self._suback[packet_id] = future
        body = struct.pack("!H", packet_id) + b"".join(_string(t) + bytes([q]) for t, q in topics)
        self._writer.write(_packet(0x82, body))
        try:
            codes = await asyncio.wait_for(asyncio.shield(future), timeout_s)
        except TimeoutError:
            raise MqttSessionError("no SUBACK") from None
        finally:
            self._suback.pop(packet_id, None)
        if any(code == 0x80 for code in codes):
            refused = [t for (t, _), code in zip(topics, codes, strict=False) if code == 0x80]
            raise MqttSessionError(f"the broker refused the subscription to {', '.join(refused)}")
        return list(codes)

    async def take(self, limit: int) -> list[Delivery[T]]:
        """Every delivery waiting (at most `limit`), once there is one; MqttSessionError once the link
        has ended and nothing is left."""
        while not self._waiting:
            if self._ended is not None:
                raise MqttSessionError(f"the broker connection ended: {self._ended}")
            self._arrived.clear()
            await self._arrived.wait()
        batch, self._waiting = self._waiting[:limit], self._waiting[limit:]
        if len(self._waiting) < self.max_waiting:
            self._room.set()
        return batch

    async def ack(self, deliveries: list[Delivery[T]]) -> None:
        """PUBACK every QoS 1 delivery, in one write."""
        acks = b"".join(b"\x40\x02" + struct.pack("!H", d.packet_id) for d in deliveries if d.qos == 1)
        if acks and self._ended is None:
            self._writer.write(acks)
            try:
                await self._writer.drain()
            except OSError as error:
                self._end(error)

    async def close(self) -> None:
        """Say DISCONNECT (the broker keeps the session) and close the socket."""
        if self._ended is None:
            with contextlib.suppress(OSError):
                self._writer.write(b"\xe0\x00")
                await asyncio.wait_for(self._writer.drain(), 1.0)
        self._end(MqttSessionError("closed"))
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._writer.close()
        with contextlib.suppress(OSError, TimeoutError):
            await asyncio.wait_for(self._writer.wait_closed(), 1.0)

    # --- behind the scenes -------------------------------------------------------------------------

    def _end(self, error: BaseException) -> None:
        if self._ended is None:
            self._ended = error
        self._arrived.set()
        for future in self._suback.values():
            if not future.done():
                future.set_exception(MqttSessionError(str(error)))

    async def _ping(self) -> None:
        while self._ended is None:
            await asyncio.sleep(self.keepalive / 2)
            with contextlib.suppress(OSError):
                self._writer.write(b"\xc0\x00")

    async def _read(self) -> None:
        buffer = bytearray()
        try:
            while True:
                await self._room.wait()
                try:
                    # The broker answers our PINGREQ every keepalive/2: silence this long is a dead link.
                    chunk = await asyncio.wait_for(self._reader.read(READ_CHUNK), self.keepalive * 1.5)
                except TimeoutError:
                    silence = f"nothing from the broker for {self.keepalive * 1.5:.0f} s"
                    raise MqttSessionError(silence) from None
                if not chunk:
                    raise MqttSessionError("the broker closed the connection")
                buffer += chunk
                used = self._split(buffer)
                del buffer[:used]
                if len(self._waiting) >= self.max_waiting:
                    self._room.clear()  # stop reading: TCP pushes back on the broker
        except (OSError, MqttSessionError, asyncio.IncompleteReadError) as error:
            self._end(error)
        except BaseException as error:
            self._end(error)
            raise

    def _split(self, buffer: bytearray) -> int:
        """Handle every whole packet at the start of `buffer`; how many bytes they took."""
        at, end = 0, len(buffer)
        arrived = False
        while at + 2 <= end:
            kind = buffer[at]
            length, shift, i = 0, 0, at + 1
            whole = True
            while True:
                if i >= end:
                    whole = False  # the remaining length itself is not all here yet
                    break
                byte = buffer[i]
                length |= (byte & 0x7F) << shift
                i += 1
                if not byte & 0x80:
                    break
                shift += 7
                if shift > 21:
                    raise MqttSessionError("malformed remaining length")
            if not whole or i + length > end:
                break
            body = bytes(buffer[i:i + length])
            packet_type = kind >> 4
            if packet_type == 3:  # PUBLISH
                self._waiting.append(self._publish(kind, body))
                arrived = True
            elif packet_type == 9 and length >= 3:  # SUBACK
                packet_id = (body[0] << 8) | body[1]
                future = self._suback.get(packet_id)
                if future is not None and not future.done():
                    future.set_result(bytes(body[2:]))
            elif packet_type != 13:  # PINGRESP needs nothing; anything else is not for a subscriber
                raise MqttSessionError(f"unexpected packet type {packet_type} from the broker")
            at = i + length
        if arrived:
            self._arrived.set()
        return at

    def _publish(self, kind: int, body: bytes) -> Delivery[T]:
        qos = (kind >> 1) & 3
        if qos > 1:
            raise MqttSessionError("a QoS 2 PUBLISH (we subscribe with QoS 1 at most)")
        topic_length = int.from_bytes(body[:2], "big")
        offset = 2 + topic_length + (2 if qos else 0)
        if len(body) < offset:
            raise MqttSessionError("a PUBLISH shorter than its topic and packet id")
        topic = body[2:2 + topic_length].decode("utf-8", "replace")
        packet_id = int.from_bytes(body[offset - 2:offset], "big") if qos else 0
        return Delivery(qos, packet_id, self._decode(topic, body[offset:]))
