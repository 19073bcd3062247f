"""The policy the companion flies: a table `actions[g, e]` of speed levels, numpy only.

Loaded from a policy artifact directory (`policies.artifacts.artifact`) or from a table export
(`policies export ART --format table --out FILE.json`, read by `policies.artifacts.table_policy`); either is
refused when it was made for another scenario, with a message saying what differs. `fixed:LEVEL`
is the baseline that flies speed level LEVEL everywhere (an A/B against a learned policy).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from policies.world.scenario import Scenario

FIXED_PREFIX = "fixed:"


class PolicyLoadError(ValueError):
    """A policy file the companion cannot fly; the message names the file and what is wrong."""


class SpeedPolicy:
    def __init__(self, actions: NDArray[np.int64], scenario: Scenario, source: str = "<memory>") -> None:
        expected = (scenario.G, scenario.E + 1)
        if actions.shape != expected:
            raise PolicyLoadError(f"{source}: actions have shape {actions.shape}, scenario needs {expected}")
        if actions[:, 1:].min() < 0 or actions[:, 1:].max() >= scenario.A:
            raise PolicyLoadError(f"{source}: speed levels outside 0..{scenario.A - 1}")
        self.actions = actions.astype(np.int64)
        # Plain nested lists: indexing them is faster than numpy scalar indexing on the hot path.
        self._table: list[list[int]] = self.actions.tolist()
        self.source = source

    def speed_level(self, global_location: int, energy: int) -> int:
        """The level to fly from (g, e), e ≥ 1."""
        return self._table[global_location][energy]

    @classmethod
    def fixed(cls, scenario: Scenario, level: int) -> SpeedPolicy:
        """Speed level `level` in every state."""
        if not 0 <= level < scenario.A:
            raise PolicyLoadError(f"{FIXED_PREFIX}{level}: speed level outside 0..{scenario.A - 1} "
                                  f"(scenario {scenario.name}: speeds_mps {list(scenario.uav.speeds_mps)})")
        from policies.exact.baselines import fixed_speed

        return cls(fixed_speed(scenario, level), scenario, f"{FIXED_PREFIX}{level}")

    @classmethod
    def from_argument(cls, text: str, scenario: Scenario) -> SpeedPolicy:
        """`--policy`: `fixed:LEVEL`, a policy artifact directory or a table export."""
        if text.startswith(FIXED_PREFIX):
            level = text[len(FIXED_PREFIX):]
            if not level.isdigit():
                raise PolicyLoadError(f"{text}: expected fixed:LEVEL with LEVEL a speed level "
                                      f"0..{scenario.A - 1}")
            return cls.fixed(scenario, int(level))
        return cls.load(text, scenario)

    @classmethod
    def load(cls, path: str | Path, scenario: Scenario) -> SpeedPolicy:
        p = Path(path)
        if p.is_dir():
            from policies.artifacts.artifact import ArtifactError, read_artifact

            try:
                artifact = read_artifact(p, scenario)
            except ArtifactError as exc:
                raise PolicyLoadError(f"{p}: {exc}") from None
            return cls(np.asarray(artifact.actions), scenario, str(p))
        from policies.artifacts.table_policy import TableError, TablePolicy

        try:
            table = TablePolicy.load(p, scenario)
        except TableError as exc:
            raise PolicyLoadError(str(exc)) from None
        return cls(np.asarray(table.actions), scenario, str(p))
