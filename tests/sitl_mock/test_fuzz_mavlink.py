"""Fuzzing the mock's MAVLink side through a real socket: garbage datagrams, and well-framed messages of
the kinds a ground station sends with any field values (NaN, infinities, extremes). The mock never
logs a traceback, keeps its world stepping, and still answers a ground station afterwards."""

from __future__ import annotations

import os
import struct
from collections.abc import Callable
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st
from mock_autopilot import MockAutopilot
from mock_clients import GroundStation
from test_ground_station import start_mock

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

pytestmark = pytest.mark.slow  # a real mock process
M = mavutil.mavlink
MESSAGES = ["COMMAND_LONG", "COMMAND_INT", "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
            "SET_MODE", "PARAM_SET", "PARAM_REQUEST_READ", "HEARTBEAT", "MANUAL_CONTROL",
            "SET_ATTITUDE_TARGET", "MISSION_COUNT", "REQUEST_DATA_STREAM", "SETUP_SIGNING",
            "FILE_TRANSFER_PROTOCOL", "TIMESYNC", "SYSTEM_TIME", "MISSION_ITEM_INT"]
_RANGES = {"int8_t": 7, "uint8_t": 8, "int16_t": 15, "uint16_t": 16, "int32_t": 31, "uint32_t": 32,
           "int64_t": 63, "uint64_t": 64}


def field_values(kind: str) -> st.SearchStrategy[Any]:
    if kind in ("float", "double"):
        width = 32 if kind == "float" else 64
        return st.floats(width=width) | st.sampled_from([0.0, -0.0, 1e38, -1e38])
    if kind == "char":
        return st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=16)
    bits = _RANGES[kind]
    low, high = (-(2 ** bits), 2 ** bits - 1) if kind.startswith("int") else (0, 2 ** bits - 1)
    return st.integers(low, high) | st.sampled_from([low, high, 0, 1])


@st.composite
def messages(draw: st.DrawFn) -> Any:
    name = draw(st.sampled_from(MESSAGES))
    cls = getattr(M, f"MAVLink_{name.lower()}_message")
    args = []
    for field, kind, length in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths, strict=True):
        if length and kind != "char":
            args.append([draw(field_values(kind)) for _ in range(length)])
        elif kind == "char" and length:
            args.append(draw(field_values(kind))[:length].encode())
        else:
            value = draw(field_values(kind))
            args.append(value.encode() if kind == "char" else value)
        if field in ("target_system",):
            args[-1] = draw(st.sampled_from([1, 0, args[-1]]))
    return cls(*args)


def test_any_mavlink_leaves_the_mock_flying_and_answering(
        mock_autopilot_factory: Callable[..., MockAutopilot], ground_station: GroundStation) -> None:
    gcs = ground_station
    mock = start_mock(mock_autopilot_factory, gcs)
    address = gcs.mock_address()
    sent = {"framed": 0, "garbage": 0}

    @given(message=messages())
    def framed(message: Any) -> None:
        try:
            packed = message.pack(gcs.conn.mav)
        except (struct.error, TypeError, ValueError, OverflowError):
            return  # pymavlink cannot even encode it: nothing to send
        gcs.conn.port.sendto(packed, address)
        sent["framed"] += 1

    @given(data=st.binary(max_size=300) | st.binary(max_size=60).map(lambda b: b"\xfd" + b))
    def garbage(data: bytes) -> None:
        gcs.conn.port.sendto(data, address)
        sent["garbage"] += 1

    framed()
    garbage()
    assert sent["framed"] > 10 and sent["garbage"] > 10
    # Whatever the fuzz did to the vehicle (armed it, changed modes), it still answers, and its world
    # still steps: the status is read over the control channel, the ACK over MAVLink.
    gcs.drain()
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) in (
        M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_TEMPORARILY_REJECTED)
    before = mock.status()["t"]
    gcs.wait("HEARTBEAT")
    assert mock.status()["t"] > before and mock.running
    assert "Traceback" not in mock.stderr(), mock.stderr()[-3000:]
