"""Fixtures shared by every test package."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from mock_autopilot import MockAutopilot
from mqtt_broker import MosquittoBroker


@pytest.fixture
def mosquitto_factory(tmp_path: Path) -> Iterator[Callable[..., MosquittoBroker]]:
    """Start real mosquitto brokers: `mosquitto_factory(persistence=False)`; all are stopped at the end."""
    brokers: list[MosquittoBroker] = []

    def start(*, persistence: bool = False) -> MosquittoBroker:
        directory = tmp_path / f"mosquitto-{len(brokers)}"
        directory.mkdir()
        broker = MosquittoBroker(directory, persistence=persistence)
        brokers.append(broker)
        broker.start()
        return broker

    yield start
    for broker in brokers:
        broker.resume()
        broker.stop()


@pytest.fixture
def mosquitto(mosquitto_factory: Callable[..., MosquittoBroker]) -> MosquittoBroker:
    """A real mosquitto broker on a free loopback port (`persistence false`), stopped after the test."""
    return mosquitto_factory()


@pytest.fixture
def mock_autopilot_factory(tmp_path: Path) -> Iterator[Callable[..., MockAutopilot]]:
    """Start `sitl_mock` processes: `mock_autopilot_factory(connect=URL, scenario=..., speedup=...)`.

    Returns a started `tests/mock_autopilot.py:MockAutopilot`; every mock is stopped at the end.
    Pick the link's port with `free_port()` (from mock_autopilot) and listen there first.
    """
    mocks: list[MockAutopilot] = []

    def start(**kwargs: object) -> MockAutopilot:
        directory = tmp_path / f"sitl-mock-{len(mocks)}"
        directory.mkdir()
        mock = MockAutopilot(directory, **kwargs)  # type: ignore[arg-type]
        mocks.append(mock)
        return mock.start()

    yield start
    for mock in mocks:
        mock.stop()
