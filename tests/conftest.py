"""Fixtures shared by every test package."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from ground_process import GroundProcess
from hypothesis import HealthCheck, settings
from mock_autopilot import MockAutopilot
from mqtt_broker import MosquittoBroker
from mqtt_security import BrokerSecurity
from postgres_server import PostgresServer

# The fuzz suites (test_fuzz_*.py): bounded and derandomized by default, so that CI runs the same
# examples every time, quickly, and a loaded machine never trips a deadline; `HYPOTHESIS_PROFILE=explore`
# searches further with fresh random examples.
settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.register_profile("explore", max_examples=2000, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def mosquitto_factory(tmp_path: Path) -> Iterator[Callable[..., MosquittoBroker]]:
    """Start real mosquitto brokers: `mosquitto_factory(persistence=False, extra=[config lines])`; all are
    stopped at the end."""
    brokers: list[MosquittoBroker] = []

    def start(*, persistence: bool = False, security: BrokerSecurity | None = None,
              extra: list[str] | None = None) -> MosquittoBroker:
        directory = tmp_path / f"mosquitto-{len(brokers)}"
        directory.mkdir()
        broker = MosquittoBroker(directory, persistence=persistence, security=security, extra=extra)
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
def broker_security(tmp_path: Path) -> BrokerSecurity:
    """Accounts (tests/mqtt_security.py DEFAULT_USERS), a CA, broker and client certificates."""
    return BrokerSecurity.make(tmp_path / "mqtt-security")


@pytest.fixture
def secure_mosquitto(mosquitto_factory: Callable[..., MosquittoBroker],
                     broker_security: BrokerSecurity) -> MosquittoBroker:
    """A real mosquitto with allow_anonymous false, a password file, the project's ACL and TLS only."""
    return mosquitto_factory(security=broker_security)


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


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[PostgresServer]:
    """One throwaway PostgreSQL 15 (initdb + pg_ctl in a temp dir) for the whole test session."""
    server = PostgresServer().start()
    yield server
    server.cleanup()


@pytest.fixture
def postgres_url(postgres_server: PostgresServer) -> str:
    """The URL of a fresh, empty database on the session's PostgreSQL."""
    return postgres_server.new_database()


@pytest.fixture
def ground_factory(tmp_path: Path) -> Iterator[Callable[..., GroundProcess]]:
    """Start `ground serve` processes: `ground_factory(mqtt_url, db_url)`; all are stopped at the end."""
    started: list[GroundProcess] = []

    def start(mqtt: str, db: str, *, extra: list[str] | None = None) -> GroundProcess:
        directory = tmp_path / f"ground-{len(started)}"
        directory.mkdir()
        ground = GroundProcess(directory, mqtt, db, extra=extra)
        started.append(ground)
        return ground.start()

    yield start
    for ground in started:
        ground.stop()
