"""Fixtures of the ground's tests: a database of either engine, `ground serve` processes."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from ground_process import GroundProcess


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A fresh, empty ground database: an SQLite file, or a database on a real PostgreSQL."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'ground.sqlite'}"
    url: str = request.getfixturevalue("postgres_url")
    return url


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
