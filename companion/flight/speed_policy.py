"""The policy the companion flies: `policies.artifacts.table_policy.TablePolicy`, looked up fast.

Loaded from a policy artifact directory or from a table export (`policies export ART --format table
--out FILE.json`), both read by `TablePolicy.load`; either is refused when it was made for another
scenario, with a message saying what differs, and when it was made in another world than the flight
world (docs/flight-world.md; `any_world` flies it anyway). `fixed:LEVEL` is the baseline that flies
speed level LEVEL everywhere (an A/B against a learned policy). Every level is flown as the flight
world flies it: no faster than the corners ahead allow (`policies.world.corners`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from policies.artifacts.table_policy import TableError, TablePolicy, checked_actions
from policies.exact.baselines import fixed_speed
from policies.world.corners import flown_levels
from policies.world.model import FLIGHT, World
from policies.world.scenario import Scenario

FIXED_PREFIX = "fixed:"
FLOWN_WORLD: World = FLIGHT
"""The world a vehicle flies; a table made in another is refused unless asked for."""


class PolicyLoadError(ValueError):
    """A policy file the companion cannot fly; the message names the file and what is wrong."""


class SpeedPolicy:
    """A `TablePolicy` with the slot loop's lookup: unchecked, on plain lists (faster than numpy
    scalar indexing on the hot path). The loop asks only for e ≥ 1, g in range."""

    def __init__(self, actions: NDArray[np.int64] | TablePolicy, scenario: Scenario, source: str = "<memory>"
                 ) -> None:
        if isinstance(actions, TablePolicy):
            self.table = actions
        else:
            try:
                self.table = TablePolicy(checked_actions(actions, scenario, source), scenario, source=source)
            except TableError as exc:
                raise PolicyLoadError(str(exc)) from None
        self.source = self.table.source
        # What the vehicle flies: the table's level, or the fastest the corners ahead allow (the
        # flight world's own rule, so that the exact evaluation of the table is of what is flown).
        flown = flown_levels(scenario)
        self._levels: list[list[int]] = [[flown[g][a] for a in row]
                                         for g, row in enumerate(self.table.actions.tolist())]

    @property
    def actions(self) -> NDArray[np.int64]:
        return self.table.actions

    def speed_level(self, global_location: int, energy: int) -> int:
        """The level to fly from (g, e), e ≥ 1: the table's, capped by the corners ahead."""
        return self._levels[global_location][energy]

    @classmethod
    def fixed(cls, scenario: Scenario, level: int) -> SpeedPolicy:
        """Speed level `level` in every state."""
        if not 0 <= level < scenario.A:
            raise PolicyLoadError(f"{FIXED_PREFIX}{level}: speed level outside 0..{scenario.A - 1} "
                                  f"(scenario {scenario.name}: speeds_mps {list(scenario.uav.speeds_mps)})")
        return cls(fixed_speed(scenario, level), scenario, f"{FIXED_PREFIX}{level}")

    @classmethod
    def from_argument(cls, text: str, scenario: Scenario, any_world: bool = False) -> SpeedPolicy:
        """`--policy`: `fixed:LEVEL`, a policy artifact directory or a table export."""
        if text.startswith(FIXED_PREFIX):
            level = text[len(FIXED_PREFIX):]
            if not level.isdigit():
                raise PolicyLoadError(f"{text}: expected fixed:LEVEL with LEVEL a speed level "
                                      f"0..{scenario.A - 1}")
            return cls.fixed(scenario, int(level))
        return cls.load(text, scenario, any_world)

    @classmethod
    def load(cls, path: str | Path, scenario: Scenario, any_world: bool = False) -> SpeedPolicy:
        try:
            table = TablePolicy.load(path, scenario)
        except TableError as exc:
            raise PolicyLoadError(str(exc)) from None
        if table.world != FLOWN_WORLD and not any_world:
            raise PolicyLoadError(
                f"{path}: made in the {table.world} world, but scenario {scenario.name} is flown in the "
                f"{FLOWN_WORLD} world (pass --fly-any-world to fly it anyway)")
        return cls(table, scenario)
