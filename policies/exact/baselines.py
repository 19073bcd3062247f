"""The paper's baselines: fly always at one speed level."""

from __future__ import annotations

import numpy as np

from policies.world.model import IntArray
from policies.world.scenario import Scenario


def fixed_speed(scenario: Scenario, level: int) -> IntArray:
    """The policy table (G, E+1) that flies speed level `level` (0 = slowest) in every decision state."""
    if not 0 <= level < scenario.A:
        raise ValueError(
            f"speed level {level} does not exist: scenario {scenario.name!r} has 0..{scenario.A - 1}"
        )
    actions = np.full((scenario.G, scenario.E + 1), level, dtype=np.int64)
    actions[:, 0] = 0  # e = 0 takes no decision
    return actions
