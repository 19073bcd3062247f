"""The companion as a real process (`python -m companion fly`), for end-to-end tests.

Each test starts it listening on a free UDP port, then the mock autopilot sending to that port
(`mock_autopilot_factory`, tests/conftest.py), and a real mosquitto where MQTT is involved.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from companion_process import CompanionProcess
from mock_autopilot import MockAutopilot

from companion.demo import offboard_loss_s
from policies.artifacts.artifact import write_artifact
from policies.exact.solver import solve_average
from policies.world.model import Model
from policies.world.scenario import load


@pytest.fixture(scope="session")
def tiny_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The exact average-reward optimum of `tiny`, as a policy artifact."""
    scenario = load("tiny")
    solution = solve_average(Model(scenario))
    return write_artifact(tmp_path_factory.mktemp("policy") / "tiny-exact-average", scenario, solution.policy,
                          algorithm="exact-average", objective="average", hyperparameters={}, steps=None,
                          seed=None)


@pytest.fixture
def companion_factory(tmp_path: Path) -> Iterator[Callable[..., CompanionProcess]]:
    started: list[CompanionProcess] = []

    def start(port: int, policy: Path | None, **kwargs: Any) -> CompanionProcess:
        directory = tmp_path / f"companion-{len(started)}"
        directory.mkdir()
        companion = CompanionProcess(directory, port, policy, **kwargs)
        started.append(companion)
        return companion

    yield start
    for companion in started:
        if companion.process.poll() is None:
            companion.process.kill()
            companion.process.wait()


@pytest.fixture
def mock_autopilot_factory(
        mock_autopilot_factory: Callable[..., MockAutopilot]) -> Callable[..., MockAutopilot]:
    """The mocks of the end-to-end flights keep PX4's offboard-loss timeout (1 s) in wall time.

    They fly faster than the clock, and the mock counts COM_OF_LOSS_T in world time: at speedup 5
    PX4's 1 s would leave the companion 0.2 s of wall time, which a loaded CI machine can miss. A
    test that sets COM_OF_LOSS_T itself keeps its own value.
    """
    def start(*, speedup: float = 1.0, extra: list[str] | None = None, **kwargs: Any) -> MockAutopilot:
        extra = list(extra or [])
        if not any(e.startswith("COM_OF_LOSS_T=") for e in extra):
            extra += ["--param", f"COM_OF_LOSS_T={offboard_loss_s(speedup)}"]
        return mock_autopilot_factory(speedup=speedup, extra=extra, **kwargs)

    return start
