"""The IoT nodes: K_c nodes in cell c, each sending a packet with probability p_c per slot flown there.

A slot counts as flown over cell c when, at the slot's start, the UAV is in the air within
`over_route_m` of the route (the scenario's `iot.radio_range_m` unless the mock is told another) and
the along-track position lies in cell c (SPEC: the cell at the start of the slot). Each node
numbers its packets from 0.

The draws are common random numbers (`sitl_mock.draws`): node j's uniform in the k-th slot over
the route on battery n (n = swaps done; k from 0 on each battery) is keyed by (seed, n, k, j), and
the node sends when it is below p_c. The key leaves out the cell: one flight is in one cell per
slot, so its packets are exactly Binomial(K_c, p_c) and independent across slots, while two
policies flown with one seed see the same uniforms at the same (n, k), coupled monotonically
across cells (a paired comparison).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from mqtt_link import FleetKey, packet_fields_text
from policies.world.scenario import Scenario
from sitl_mock.draws import CommonDraws

SCHEMA = "fast-or-slow/iot-packet/1"


@dataclass(frozen=True)
class Packet:
    cell: int
    node_index: int
    seq: int
    ts: float
    slot: int

    @property
    def node(self) -> str:
        return f"c{self.cell}n{self.node_index}"

    @property
    def topic(self) -> str:
        return f"fastorslow/iot/{self.cell}/{self.node_index}"

    def payload(self, key: FleetKey | None = None) -> str:
        """The packet as JSON; with the fleet key, signed by its node (the `mac` field)."""
        ts = round(self.ts, 3)
        document: dict[str, Any] = {"schema": SCHEMA, "node": self.node, "cell": self.cell,
                                    "node_index": self.node_index, "seq": self.seq, "ts": ts,
                                    "slot": self.slot}
        if key is not None:
            fields = packet_fields_text(SCHEMA, self.node, self.cell, self.node_index, self.seq, ts,
                                        self.slot)
            document["mac"] = key.tag(self.node, fields)
        return json.dumps(document, separators=(",", ":"))


class IoTNodes:
    def __init__(self, scenario: Scenario, draws: CommonDraws) -> None:
        self.p = scenario.iot.p
        self.nodes_per_cell = scenario.iot.nodes_per_cell
        self.draws = draws
        self._seq = [[0] * k for k in self.nodes_per_cell]
        self._battery = 0
        self._battery_slot = 0
        """k: slots over the route drawn so far on battery `_battery`."""

    def send(self, cell: int, slot: int, ts: float, battery: int = 0) -> list[Packet]:
        """The packets cell `cell`'s nodes send in slot `slot`, the next slot over the route on
        battery `battery` (each node independently, p_c)."""
        if battery != self._battery:
            self._battery, self._battery_slot = battery, 0
        k = self._battery_slot
        self._battery_slot += 1
        packets = []
        p = self.p[cell]
        for node in range(self.nodes_per_cell[cell]):
            if self.draws.uniform("iot", battery, k, node) < p:
                packets.append(Packet(cell, node, self._seq[cell][node], ts, slot))
                self._seq[cell][node] += 1
        return packets
