"""What the companions publish for the ground, parsed: one record per MQTT message, or a reason why not.

Topics (`fastorslow/uav/<uav_id>/<leaf>`, written by the companion's `report/reporter.py` and
`iot/forwarder.py`; docs/ground.md has the payloads):
- `data`   QoS 1: one IoT packet the companion stored, `{"schema": "fast-or-slow/uav-data/1", "uav_id",
  "ts", "received_at", "packet": {the node's packet}}`;
- `status` QoS 1, retained: `{"schema": "fast-or-slow/uav-status/1", "uav_id", "state", "ts"}`;
- `slot`   QoS 0: `{"schema": "fast-or-slow/uav-slot/1", "uav_id", "ts", "slot", "kind", ...}`;
- `event`  QoS 1: `{"schema": "fast-or-slow/uav-event/1", "uav_id", "ts", "kind", ...}`.

Nothing from the network is trusted: a payload that is not what its topic promises becomes a
`Quarantined` record (kept with the reason and the raw bytes), never an exception.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any

TOPIC_ROOT = "fastorslow/uav"
LEAVES = ("data", "status", "slot", "event")
SUBSCRIPTIONS = tuple(f"{TOPIC_ROOT}/+/{leaf}" for leaf in LEAVES)
SCHEMAS = {
    "data": "fast-or-slow/uav-data/1",
    "status": "fast-or-slow/uav-status/1",
    "slot": "fast-or-slow/uav-slot/1",
    "event": "fast-or-slow/uav-event/1",
}
PACKET_SCHEMA = "fast-or-slow/iot-packet/1"
STATUS_STATES = ("online", "offline")
TOPIC_PATTERN = re.compile(rf"{TOPIC_ROOT}/([a-z0-9][a-z0-9_-]*)/({'|'.join(LEAVES)})")
MAX_PAYLOAD = 64 * 1024
NAME_PATTERN = re.compile(r"[A-Za-z0-9_.:-]{1,64}")


class MalformedMessageError(ValueError):
    """A message that is not what its topic promises; the text says what is wrong."""


@dataclass(frozen=True)
class Packet:
    """One IoT packet a UAV collected, as the ground stores it (unique by uav, node, seq)."""

    uav: str
    node: str
    cell: int
    node_index: int
    seq: int
    ts: float
    """The node's time when it sent the packet (the mock's world time)."""
    slot: int
    """The slot the node sent it in: the `d` of that slot."""
    received_at: float | None
    """The companion's wall clock when it stored the packet."""
    forwarded_at: float
    """The companion's wall clock when it forwarded the packet (the envelope's `ts`)."""
    payload: str
    """The message as received (the companion's envelope around the node's packet), JSON text."""


@dataclass(frozen=True)
class Status:
    uav: str
    state: str
    ts: float


@dataclass(frozen=True)
class SlotReport:
    """One slot as the companion saw and flew it (its `SlotRecord`, as reported)."""

    uav: str
    ts: float
    slot: int
    kind: str
    """"route", "depleted", "away" or "no_state", as the companion names them."""
    speed_level: int | None
    energy: int | None
    cell: int | None
    along_m: float | None
    payload: str


@dataclass(frozen=True)
class Event:
    uav: str
    ts: float
    kind: str
    phase: str | None
    """The return-to-charge phase, for `return_to_charge` events."""
    payload: str


@dataclass(frozen=True)
class Quarantined:
    topic: str
    payload: bytes
    reason: str


Record = Packet | Status | SlotReport | Event | Quarantined


def parse(topic: str, payload: bytes) -> Record:
    """The record in one MQTT message; a `Quarantined` one (never an exception) if it is malformed."""
    try:
        return _parse(topic, payload)
    except MalformedMessageError as error:
        # Kept for whoever investigates, bounded, and as text a database takes (no NUL).
        return Quarantined(topic.replace("\x00", "\\0")[:512], payload[:MAX_PAYLOAD], str(error)[:512])


def _parse(topic: str, payload: bytes) -> Packet | Status | SlotReport | Event:
    match = TOPIC_PATTERN.fullmatch(topic)
    if match is None:
        raise MalformedMessageError(f"topic {topic!r} is not {TOPIC_ROOT}/<uav_id>/<{'|'.join(LEAVES)}>")
    uav, leaf = match.group(1), match.group(2)
    if len(payload) > MAX_PAYLOAD:
        raise MalformedMessageError(f"payload of {len(payload)} bytes (at most {MAX_PAYLOAD})")
    try:
        text = payload.decode("utf-8")
        document = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise MalformedMessageError(f"payload is not JSON in UTF-8: {error}") from None
    if not isinstance(document, dict):
        raise MalformedMessageError(f"payload is a JSON {type(document).__name__}, not an object")
    if document.get("schema") != SCHEMAS[leaf]:
        raise MalformedMessageError(f"field 'schema' must be {SCHEMAS[leaf]!r}, "
                                    f"got {document.get('schema')!r}")
    if document.get("uav_id") != uav:
        raise MalformedMessageError(f"field 'uav_id' is {document.get('uav_id')!r}, the topic says {uav!r}")
    ts = _number(document, "ts")
    if leaf == "data":
        return _packet(uav, ts, document, text)
    if leaf == "status":
        state = document.get("state")
        if state not in STATUS_STATES:
            raise MalformedMessageError(f"field 'state' must be one of {STATUS_STATES}, got {state!r}")
        return Status(uav, str(state), ts)
    if leaf == "slot":
        kind = _text(document, "kind")
        return SlotReport(uav, ts, _count(document, "slot"), kind, _optional_count(document, "speed_level"),
                          _optional_count(document, "energy"), _optional_count(document, "cell"),
                          _optional_number(document, "along_m"), text)
    kind = _text(document, "kind")
    phase = document.get("phase") if kind == "return_to_charge" else None
    if phase is not None and not (isinstance(phase, str) and NAME_PATTERN.fullmatch(phase)):
        raise MalformedMessageError(f"field 'phase' must be a name ({NAME_PATTERN.pattern}), got {phase!r}")
    return Event(uav, ts, kind, phase, text)


def _packet(uav: str, ts: float, document: dict[str, Any], text: str) -> Packet:
    packet = document.get("packet")
    if not isinstance(packet, dict):
        raise MalformedMessageError(f"field 'packet' must be an object, got {type(packet).__name__}")
    if packet.get("schema") != PACKET_SCHEMA:
        raise MalformedMessageError(f"packet field 'schema' must be {PACKET_SCHEMA!r}, "
                                    f"got {packet.get('schema')!r}")
    cell = _count(packet, "cell", "packet field")
    node_index = _count(packet, "node_index", "packet field")
    node = packet.get("node")
    if node != f"c{cell}n{node_index}":
        raise MalformedMessageError(f"packet field 'node' is {node!r}, but cell {cell} and node_index "
                                    f"{node_index} make c{cell}n{node_index}")
    return Packet(uav, str(node), cell, node_index, _count(packet, "seq", "packet field"),
                  _number(packet, "ts", "packet field"), _count(packet, "slot", "packet field"),
                  _optional_number(document, "received_at"), ts, text)


def _number(document: dict[str, Any], key: str, where: str = "field") -> float:
    value = document.get(key)
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise MalformedMessageError(f"{where} {key!r} must be a finite number, got {value!r}")
    return float(value)


def _optional_number(document: dict[str, Any], key: str) -> float | None:
    return None if document.get(key) is None else _number(document, key)


def _count(document: dict[str, Any], key: str, where: str = "field") -> int:
    value = document.get(key)
    # bool is an int in Python; `true` for a sequence number is malformed.
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < 2**62:
        raise MalformedMessageError(f"{where} {key!r} must be an integer ≥ 0, got {value!r}")
    return value


def _optional_count(document: dict[str, Any], key: str) -> int | None:
    return None if document.get(key) is None else _count(document, key)


def _text(document: dict[str, Any], key: str) -> str:
    value = document.get(key)
    if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value):
        raise MalformedMessageError(f"field {key!r} must be a name ({NAME_PATTERN.pattern}), got {value!r}")
    return value
