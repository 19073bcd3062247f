"""The pure parts of the pymavlink link: PX4's custom_mode, the URL (the key file: tests/mavlink_link)."""

from __future__ import annotations

import pytest

from companion.vehicle.interface import COMMAND_ANSWER_S, FlightMode
from companion.vehicle.pymavlink_vehicle import COMMAND_RETRIES, COMMAND_TIMEOUT_S, flight_mode, pymavlink_url


def px4(main: int, sub: int = 0) -> int:
    return main << 16 | sub << 24


@pytest.mark.parametrize(("custom_mode", "mode"), [
    (px4(6), FlightMode.OFFBOARD), (px4(3), FlightMode.POSCTL), (px4(2), FlightMode.ALTCTL),
    (px4(1), FlightMode.MANUAL), (px4(4, 2), FlightMode.TAKEOFF), (px4(4, 3), FlightMode.HOLD),
    (px4(4, 4), FlightMode.MISSION), (px4(4, 5), FlightMode.RETURN_TO_LAUNCH), (px4(4, 6), FlightMode.LAND),
    (px4(4, 1), FlightMode.READY), (px4(5), FlightMode.OTHER), (px4(4, 8), FlightMode.OTHER),
    (px4(7), FlightMode.OTHER),
])
def test_px4_custom_modes_map_as_mavsdk_maps_them(custom_mode: int, mode: FlightMode) -> None:
    assert flight_mode(custom_mode) is mode


@pytest.mark.parametrize(("url", "device"), [
    ("udpin://0.0.0.0:14540", ("udpin:0.0.0.0:14540", 57600)),
    ("udpout://10.0.0.2:14550", ("udpout:10.0.0.2:14550", 57600)),
    ("tcpout://127.0.0.1:5760", ("tcp:127.0.0.1:5760", 57600)),
    ("tcpin://0.0.0.0:5760", ("tcpin:0.0.0.0:5760", 57600)),
    ("serial:///dev/ttyACM0:921600", ("/dev/ttyACM0", 921600)),
    ("serial:///dev/ttyS1", ("/dev/ttyS1", 57600)),
])
def test_mavsdk_urls_become_pymavlink_devices(url: str, device: tuple[str, int]) -> None:
    assert pymavlink_url(url) == device


def test_a_command_gives_up_within_the_vehicles_bound() -> None:
    assert COMMAND_RETRIES * COMMAND_TIMEOUT_S <= COMMAND_ANSWER_S
