"""From estimates to a scenario: the world the estimates describe, as an ordinary scenario file.

The calibrated scenario is the prior scenario with
- `iot.p` = the posterior mean of each cell;
- `charging.mean_slots` = the measured swap time (the time away less the world's flight out and
  back; in the paper's world a charge is the depleted slot plus CH(g) for z slots, so z = mean slots
  away − 1), at least 1;
- with `learn_energy`, `uav.energy_cost` = the measured units per slot at each level, rounded to the
  model's whole units (at least 1; a level never flown keeps the prior's cost). Off by default: in
  the paper's world m_a is a constant of the model, and what a slot at level a costs in the air mixes
  in the speed changes within it (a slot at the fastest level that starts from the slowest costs
  less than m_2: the mock measured 3.1 units against m_2 = 4 on rect5), so re-planning with it
  optimizes a world other than the one the table is judged in. The estimate is reported either way.
Everything else (route, reward, learning, flight) is the prior's.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from policies.estimate.estimator import EstimateError, Estimates
from policies.world.scenario import Scenario, from_dict


def calibrated(prior: Scenario, estimates: Estimates, name: str | None = None, *,
               learn_energy: bool = False) -> Scenario:
    d = prior.to_dict()
    d["name"] = name or f"{prior.name}-calibrated"
    d["iot"]["p"] = [float(p) for p in estimates.p]
    if estimates.swap_slots.samples > 0:
        d["charging"]["mean_slots"] = max(estimates.swap_slots.mean, 1.0)
    if learn_energy:
        d["uav"]["energy_cost"] = [
            max(1, round(e.mean)) if e.samples > 0 else cost
            for e, cost in zip(estimates.energy, prior.uav.energy_cost, strict=True)
        ]
    return from_dict(d, source=f"{prior.source} (calibrated)")


def to_toml(scenario: Scenario, header: str = "") -> str:
    """The scenario as a TOML file `policies.world.scenario.load` reads back to an equal scenario."""
    d = scenario.to_dict()
    lines = [f"# {line}" for line in header.splitlines()]
    lines.append(f"name = {json.dumps(d.pop('name'))}")
    for table, values in d.items():
        lines += ["", f"[{table}]"]
        lines += [f"{key} = {_value(value)}" for key, value in values.items()]
    return "\n".join(lines) + "\n"


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)  # repr round-trips a float exactly
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def read_slot_log(path: Path) -> Iterator[tuple[int, dict[str, Any]]]:
    """(line number, record) of one slot log; a line that is not a JSON object names file and line."""
    try:
        handle = path.open(encoding="utf-8")
    except OSError as exc:
        raise EstimateError(f"{path}: cannot read slot log ({exc.strerror})") from None
    with handle:
        for number, line in enumerate(handle, 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as exc:
                raise EstimateError(f"{path}:{number}: not JSON ({exc.msg})") from None
            if not isinstance(record, dict):
                raise EstimateError(f"{path}:{number}: expected a JSON object")
            yield number, record
