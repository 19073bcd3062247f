"""The control channel: one JSON object per UDP datagram to 127.0.0.1:PORT, one JSON reply.

Requests: `{"fault": KIND, "at": S?, NAME: VALUE, ...}` injects a fault (sitl_mock.faults), at
once or at world time S; `{"query": "status"}` answers the vehicle's true state and the counters;
`{"query": "stop"}` ends the mock. Replies carry `"ok": true` or `"ok": false, "error": ...`.
"""

from __future__ import annotations

import asyncio
import json
import logging
from typing import Any, Protocol, cast

from policies.io.finite_json import dumps_finite
from sitl_mock.faults import Fault, FaultError, parse_request

log = logging.getLogger(__name__)


class Controllable(Protocol):
    """What the control channel needs of the mock (`sitl_mock.autopilot.Autopilot`)."""

    def status(self) -> dict[str, Any]:
        """The vehicle's true state and the counters."""
        ...

    def stop(self) -> None: ...

    def inject(self, fault: Fault) -> float:
        """Apply `fault` now, or schedule it for its time; returns the world time now."""
        ...


class _ControlProtocol(asyncio.DatagramProtocol):
    def __init__(self, autopilot: Controllable) -> None:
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
            self.transport.sendto(dumps_finite(reply).encode(), addr)


def answer(autopilot: Controllable, data: bytes) -> dict[str, Any]:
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
    now = autopilot.inject(fault)
    return {"ok": True, "fault": fault.kind, "t": round(now, 3)}


async def open_control_channel(autopilot: Controllable, port: int) -> tuple[asyncio.DatagramTransport, int]:
    """Listen on 127.0.0.1:`port` (0: a port the kernel picks); returns the transport and the port bound."""
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(lambda: _ControlProtocol(autopilot),
                                                       local_addr=("127.0.0.1", port))
    return transport, int(transport.get_extra_info("sockname")[1])
