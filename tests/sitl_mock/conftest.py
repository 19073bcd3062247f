"""Fixtures of the mock's tests: MAVSDK connected to a mock, and a pymavlink ground station.

The clients themselves live in mock_clients.py (a unique module name: test modules import it).
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable, Iterator
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mock_autopilot import MockAutopilot
from mock_clients import GroundStation, MavsdkSide, destroy_mavsdk

from companion.ports import free_port


@pytest.fixture
async def mavsdk_mock(mock_autopilot_factory: Callable[..., MockAutopilot],
                      request: pytest.FixtureRequest) -> AsyncIterator[MavsdkSide]:
    """MAVSDK listening on a free port and a mock sending to it (args from `@pytest.mark.mock(...)`)."""
    marker = request.node.get_closest_marker("mock")
    kwargs: dict[str, Any] = dict(marker.kwargs) if marker else {}
    port = free_port()
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    mavsdk = Mavsdk(config)
    try:
        connection = await mavsdk.add_any_connection(f"udpin://0.0.0.0:{port}")
        mock = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", **kwargs)
        system = await mavsdk.first_autopilot(15.0)
        assert system is not None, f"MAVSDK found no autopilot:\n{mock.stderr()}"
        yield MavsdkSide(mavsdk, system, mock, connection)
    finally:
        await destroy_mavsdk(mavsdk)


@pytest.fixture
def ground_station() -> Iterator[GroundStation]:
    gcs = GroundStation(free_port())
    yield gcs
    gcs.close()


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "mock(**kwargs): arguments of the mock started by mavsdk_mock")
