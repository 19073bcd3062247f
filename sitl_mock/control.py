"""The control channel: one JSON object per UDP datagram to 127.0.0.1:PORT, one JSON reply.

Requests: `{"fault": KIND, "at": S?, NAME: VALUE, ...}` injects a fault (sitl_mock.faults), at
once or at world time S; `{"query": "status"}` answers the vehicle's true state and the counters;
`{"query": "stop"}` ends the mock. Replies carry `"ok": true` or `"ok": false, "error": ...`.
"""

from __future__ import annotations

import asyncio
import json
import logging
from typing import TYPE_CHECKING, Any, cast

from sitl_mock.faults import FaultError, parse_request

if TYPE_CHECKING:
    from sitl_mock.autopilot import Autopilot

log = logging.getLogger(__name__)


class _ControlProtocol(asyncio.DatagramProtocol):
    def __init__(self, autopilot: Autopilot) -> None:
        self.autopilot = autopilot
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        try:
            reply = answer(self.autopilot, data)
        except Exception as exc:  # a control request must never stop the vehicle
            log.exception("control request failed")
            reply = {"ok": False, "error": f"control: {exc}"}
        if self.transport is not None:
            self.transport.sendto(json.dumps(reply).encode(), addr)


def answer(autopilot: Autopilot, data: bytes) -> dict[str, Any]:
    try:
        request = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        return {"ok": False, "error": f"control: not JSON ({exc})"}
    if not isinstance(request, dict):
        return {"ok": False, "error": "control: expected a JSON object"}
    if "query" in request:
        if request["query"] == "status":
            return {"ok": True, **autopilot.status()}
        if request["query"] == "stop":
            autopilot.stop()
            return {"ok": True}
        return {"ok": False, "error": f"control: unknown query {request['query']!r} (status, stop)"}
    try:
        fault = parse_request(request)
    except FaultError as exc:
        return {"ok": False, "error": str(exc)}
    now = autopilot.clock.now()
    if fault.at_s is None or fault.at_s <= now:
        autopilot.apply_fault(fault, now)
    else:
        autopilot.schedule.add(fault)
    return {"ok": True, "fault": fault.kind, "t": round(now, 3)}


async def open_control_channel(autopilot: Autopilot, port: int) -> asyncio.DatagramTransport:
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(lambda: _ControlProtocol(autopilot),
                                                       local_addr=("127.0.0.1", port))
    autopilot.control_port = transport.get_extra_info("sockname")[1]
    return transport
