"""Wrong beliefs to start from: the benches' and tests' priors."""

from __future__ import annotations

from policies.world.scenario import Scenario, from_dict


def rotated_rates(scenario: Scenario, shift: int = 1) -> Scenario:
    """The same world with the cells' rates rotated: cell c believed to have cell (c + shift)'s p."""
    d = scenario.to_dict()
    p = list(scenario.iot.p)
    d["iot"]["p"] = [p[(c + shift) % len(p)] for c in range(len(p))]
    d["name"] = f"{scenario.name}-rotated"
    return from_dict(d, source=f"{scenario.source} (rates rotated by {shift})")
