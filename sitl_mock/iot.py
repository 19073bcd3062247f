"""The IoT nodes: K_c nodes in cell c, each sending a packet with probability p_c per slot flown there.

A slot counts as flown over cell c when, at the slot's start, the UAV is in the air within
`over_route_m` of the route and the along-track position lies in cell c (SPEC: the cell at the
start of the slot). The draws are seeded; each node numbers its packets from 0.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass

from policies.world.scenario import Scenario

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

    def payload(self) -> str:
        return json.dumps({"schema": SCHEMA, "node": self.node, "cell": self.cell,
                           "node_index": self.node_index, "seq": self.seq, "ts": round(self.ts, 3),
                           "slot": self.slot}, separators=(",", ":"))


class IoTNodes:
    def __init__(self, scenario: Scenario, rng: random.Random) -> None:
        self.p = scenario.iot.p
        self.nodes_per_cell = scenario.iot.nodes_per_cell
        self.rng = rng
        self._seq = [[0] * k for k in self.nodes_per_cell]

    def send(self, cell: int, slot: int, ts: float) -> list[Packet]:
        """The packets cell `cell`'s nodes send in slot `slot` (each node independently, p_c)."""
        packets = []
        p = self.p[cell]
        for node in range(self.nodes_per_cell[cell]):
            if self.rng.random() < p:
                packets.append(Packet(cell, node, self._seq[cell][node], ts, slot))
                self._seq[cell][node] += 1
        return packets
