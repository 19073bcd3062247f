"""Is this a packet of the contract, from a node of this world, sent at a plausible time? Checked before
the store sees it, so that nothing a node (or anyone else on the broker) sends can stop the
collector, stand in for a real packet, or be counted as one.

Each refusal has a short `kind` (the store counts quarantined payloads per kind) and a message naming
the first thing wrong. The checks, in order:

- `size`: at most `max_bytes` (a real packet is about 230 bytes with its authenticator);
- `json`: UTF-8 JSON, one flat object (nothing nested: refused before json.loads recurses);
- `contract`: `schema` is fast-or-slow/iot-packet/1; no field but the contract's (and `mac`); each
  of its type: integers ≥ 0 and within int64 (SQLite's INTEGER), `ts` a finite number ≥ 0;
- `topic`: fastorslow/iot/<cell>/<node>, matching the payload's cell and node_index; `node` is
  c<cell>n<node_index>;
- `range`: the cell is one of the scenario's and the node one of that cell's K_c;
- `time`: `ts` within one slot of `slot · slot_s`, and `slot` at most `slot_ahead` slots past the
  autopilot's current slot (a packet from the past is plausible: the broker may have held it; one
  from the future is not). Before the autopilot's clock is known, the slot is not judged;
- `authenticator`: with a fleet key, `mac` is the node's HMAC over the fields (`mqtt_link`).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field

from mqtt_link import FleetKey, packet_fields_text
from policies.world.scenario import Scenario

PACKET_SCHEMA = "fast-or-slow/iot-packet/1"
TOPIC_PATTERN = re.compile(r"fastorslow/iot/(\d{1,9})/(\d{1,9})")
INT64_MAX = 2**63 - 1
MAX_PACKET_BYTES = 1024
_FIELDS = {"schema", "node", "cell", "node_index", "seq", "ts", "slot"}
_OPTIONAL = {"mac"}


class MalformedPacketError(ValueError):
    """A payload that is not a packet of this world; `kind` says which check refused it."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class IotPacket:
    """One packet as a node sent it (the contract's fields) plus where it came from."""

    node: str
    cell: int
    node_index: int
    seq: int
    ts: float
    slot: int
    topic: str
    payload: bytes


@dataclass(frozen=True)
class PacketRules:
    """What a packet must satisfy beyond the contract: this world's nodes, the clock, the key."""

    nodes_per_cell: tuple[int, ...] | None = None
    """K_c of each cell (None: any cell and node, as a collector without a scenario takes)."""
    slot_s: float | None = None
    key: FleetKey | None = None
    """With a key every packet must carry its node's authenticator."""
    current_slot: Callable[[], int | None] = field(default=lambda: None, compare=False)
    """The autopilot's slot now (None while unknown)."""
    slot_ahead: int = 2
    max_bytes: int = MAX_PACKET_BYTES

    @classmethod
    def of(cls, scenario: Scenario, key: FleetKey | None = None) -> PacketRules:
        return cls(scenario.iot.nodes_per_cell, scenario.uav.slot_s, key)


def _integer(document: dict[str, object], name: str) -> int:
    value = document.get(name)
    # bool is an int in Python; a node sending `true` for a sequence number is malformed.
    if not isinstance(value, int) or isinstance(value, bool):
        raise MalformedPacketError("contract", f"field {name!r} must be an integer, got {_shown(value)}")
    if value < 0:
        raise MalformedPacketError("contract", f"field {name!r} must be ≥ 0, got {_shown(value)}")
    if value > INT64_MAX:
        raise MalformedPacketError("contract", f"field {name!r} must be at most 2^63-1 (SQLite's INTEGER), "
                                               f"got {_shown(value)}")
    return value


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def parse_packet(topic: str, payload: bytes, rules: PacketRules | None = None) -> IotPacket:
    """The packet in `payload` received on `topic`, or MalformedPacketError naming the first thing wrong."""
    rules = rules or PacketRules()
    if len(payload) > rules.max_bytes:
        raise MalformedPacketError("size", f"payload of {len(payload):,} bytes, over the limit of "
                                           f"{rules.max_bytes:,}")
    match = TOPIC_PATTERN.fullmatch(topic)
    if match is None:
        raise MalformedPacketError("topic", f"topic {topic[:80]!r} is not fastorslow/iot/<cell>/<node>")
    # A packet is one flat object: refuse nesting before json.loads recurses into it.
    if payload.count(b"[") + payload.count(b"{") > 1:
        raise MalformedPacketError("json", "payload nests objects or arrays (a packet is one flat object)")
    try:
        document = json.loads(payload)
    except (UnicodeDecodeError, ValueError, RecursionError) as error:
        raise MalformedPacketError("json", f"payload is not JSON: {error}") from None
    if not isinstance(document, dict):
        raise MalformedPacketError("json", f"payload is a JSON {type(document).__name__}, not an object")
    if document.get("schema") != PACKET_SCHEMA:
        raise MalformedPacketError("contract", f"field 'schema' must be {PACKET_SCHEMA!r}, "
                                               f"got {_shown(document.get('schema'))}")
    unknown = set(document) - _FIELDS - _OPTIONAL
    if unknown:
        names = ", ".join(sorted(map(repr, unknown)))
        raise MalformedPacketError("contract", f"unknown field(s) {names[:80]}")
    cell = _integer(document, "cell")
    node_index = _integer(document, "node_index")
    seq = _integer(document, "seq")
    slot = _integer(document, "slot")
    ts = document.get("ts")
    if not isinstance(ts, int | float) or isinstance(ts, bool) or not math.isfinite(ts):
        raise MalformedPacketError("contract", f"field 'ts' must be a finite number, got {_shown(ts)}")
    if ts < 0:
        raise MalformedPacketError("contract", f"field 'ts' must be ≥ 0, got {_shown(ts)}")
    node = document.get("node")
    if node != f"c{cell}n{node_index}":
        raise MalformedPacketError("topic", f"field 'node' is {_shown(node)}, but cell {cell} and node_index "
                                            f"{node_index} make c{cell}n{node_index}")
    if (int(match.group(1)), int(match.group(2))) != (cell, node_index):
        raise MalformedPacketError("topic", f"topic {topic!r} does not match cell {cell}, "
                                            f"node_index {node_index}")
    _check_world(rules, cell, node_index, float(ts), slot)
    if rules.key is not None:
        mac = document.get("mac")
        fields = packet_fields_text(PACKET_SCHEMA, node, cell, node_index, seq, ts, slot)
        if not isinstance(mac, str) or not rules.key.verify(node, fields, mac):
            raise MalformedPacketError("authenticator", f"no valid authenticator for node {node}")
    return IotPacket(node, cell, node_index, seq, float(ts), slot, topic, payload)


def _check_world(rules: PacketRules, cell: int, node_index: int, ts: float, slot: int) -> None:
    if rules.nodes_per_cell is not None:
        cells = len(rules.nodes_per_cell)
        if cell >= cells:
            raise MalformedPacketError("range", f"cell {cell} is not one of the scenario's 0..{cells - 1}")
        if node_index >= rules.nodes_per_cell[cell]:
            raise MalformedPacketError("range", f"node {node_index} is not one of cell {cell}'s "
                                                f"{rules.nodes_per_cell[cell]} nodes")
    if rules.slot_s is not None and abs(ts - slot * rules.slot_s) > rules.slot_s:
        raise MalformedPacketError("time", f"ts {ts:g} s is not within a slot of slot {slot} "
                                           f"({slot * rules.slot_s:g} s)")
    now = rules.current_slot()
    if now is not None and slot > now + rules.slot_ahead:
        raise MalformedPacketError("time", f"slot {slot} is ahead of the autopilot's slot {now}")
