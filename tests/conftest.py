"""Fixtures shared by every test package."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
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
