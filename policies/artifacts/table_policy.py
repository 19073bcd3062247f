"""A policy as the table `actions[g, e]` of speed levels, with numpy alone (no torch on the companion).

    policy = TablePolicy.load("paper-d3ql-average.json", scenario)   # refuses a table for another world
    policy = TablePolicy.load("artifacts/paper-d3ql-average", scenario)  # the same from an artifact
    level = policy.speed_level(g, e)                                  # speed level at (g, e), e ≥ 1

The one reader of both documents a policy comes in: an artifact directory
(`policies.artifacts.artifact`, checked there) or a table export (`policies.artifacts.table`).
Loading a table export checks, and refuses with a `TableError` that says what differs:
- the format and its version (`fast-or-slow/policy-table`, 1);
- the table's checksum (`actions_sha256`, the SHA-256 of the compact JSON of `actions`);
- that the scenario it records matches its `scenario_fingerprint`;
- when the caller says which world it flies, that the table was made for exactly that world
  (`charging.mean_slots: table 10.0, scenario 15.0`);
- the shape (G, E+1) and that every entry is a speed level of that world.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from policies.artifacts.artifact import ArtifactError, read_artifact, scenario_differences
from policies.artifacts.table import TABLE_FORMAT, TABLE_FORMAT_VERSION, actions_checksum
from policies.io.bounded_read import read_json_file
from policies.world.model import WORLDS, World
from policies.world.scenario import Scenario, ScenarioError, from_dict

MAX_TABLE_BYTES = 64 << 20
"""A table of the largest world (limits.MAX_STATES entries of one or two digits) fits in this."""


class TableError(ValueError):
    """A policy table cannot be used; the message names the file and what is wrong."""


def _check_levels(actions: Any, source: str) -> None:
    """A list of lists of plain integers: `1.7`, `true` and `"1"` are not speed levels."""
    if not isinstance(actions, list) or not all(isinstance(row, list) for row in actions):
        raise TableError(f"{source}: actions: expected a (G, E+1) table (a list of lists)")
    for g, row in enumerate(actions):
        for e, level in enumerate(row):
            if not isinstance(level, int) or isinstance(level, bool) or not -(2**63) <= level < 2**63:
                raise TableError(f"{source}: actions[{g}][{e}] = {json.dumps(level)[:40]} is not an "
                                 "integer speed level")


def checked_actions(actions: Any, scenario: Scenario, source: str) -> NDArray[np.int64]:
    """`actions` as a read-only int64 table of shape (G, E+1) holding speed levels, or `TableError`."""
    shape = (scenario.G, scenario.E + 1)
    ragged = isinstance(actions, list) and any(
        not isinstance(row, list) or len(row) != shape[1] for row in actions)
    if isinstance(actions, list) and (len(actions) != shape[0] or ragged):
        raise TableError(f"{source}: actions: expected shape {shape} (G, E+1)")
    try:
        table = np.array(actions, dtype=np.int64)
    except (TypeError, ValueError, OverflowError):
        raise TableError(f"{source}: actions: expected a (G, E+1) table of integers") from None
    if table.shape != shape:
        raise TableError(f"{source}: actions: expected shape {shape} (G, E+1), got {table.shape}")
    if table[:, 1:].min() < 0 or table[:, 1:].max() >= scenario.A:
        raise TableError(f"{source}: actions: speed levels must be in 0..{scenario.A - 1}")
    table.setflags(write=False)
    return table


@dataclass(frozen=True)
class TablePolicy:
    """The greedy speed level of every state of one scenario, `actions[g, e]`."""

    actions: NDArray[np.int64]
    """Shape (G, E+1); entry e = 0 unused (the depleted slot takes no decision)."""
    scenario: Scenario
    algorithm: str = ""
    objective: str = ""
    source: str = "<memory>"
    """Where the table was read from."""
    world: World = "paper"
    """The world the table was made in (tables older than the flight world: "paper")."""

    @classmethod
    def load(cls, path: str | Path, scenario: Scenario | None = None) -> TablePolicy:
        """Read and check an artifact directory or a table export; with `scenario`, refuse it unless
        made for that world."""
        where = Path(path)
        if where.is_dir():
            try:
                artifact = read_artifact(where, scenario)
            except ArtifactError as exc:
                raise TableError(str(exc)) from None
            assert artifact.scenario is not None
            return cls(checked_actions(artifact.actions, artifact.scenario, str(where)), artifact.scenario,
                       artifact.algorithm, artifact.objective, str(where), artifact.world)
        doc = read_json_file(where, MAX_TABLE_BYTES, what="policy table", error=TableError,
                             missing=f"{where}: no such policy table")
        return cls.from_document(doc, str(where), scenario)

    @classmethod
    def from_document(cls, doc: Any, source: str, scenario: Scenario | None = None) -> TablePolicy:
        if not isinstance(doc, dict):
            raise TableError(f"{source}: expected a JSON object")
        if doc.get("format") != TABLE_FORMAT:
            raise TableError(f"{source}: unknown format {doc.get('format')!r} (expected {TABLE_FORMAT!r})")
        if doc.get("format_version") != TABLE_FORMAT_VERSION:
            raise TableError(f"{source}: unsupported format_version {doc.get('format_version')!r} "
                             f"(this version reads {TABLE_FORMAT_VERSION})")
        for key in ("scenario", "scenario_fingerprint", "actions", "actions_sha256"):
            if key not in doc:
                raise TableError(f"{source}: missing key {key!r}")
        _check_levels(doc["actions"], source)
        actual = actions_checksum(doc["actions"])
        if actual != doc["actions_sha256"]:
            raise TableError(f"{source}: checksum mismatch for actions: the file says sha256 "
                             f"{doc['actions_sha256']}, the table has {actual}")
        try:
            made_for = from_dict(doc["scenario"], source=f"{source} scenario")
        except ScenarioError as exc:
            raise TableError(str(exc)) from None
        if made_for.fingerprint() != doc["scenario_fingerprint"]:
            raise TableError(f"{source}: scenario_fingerprint does not match the scenario it records")
        if scenario is not None:
            differences = scenario_differences(made_for.to_dict(), scenario.to_dict())
            if differences:
                joined = "; ".join(d.replace(": artifact ", ": table ") for d in differences)
                raise TableError(f"{source}: made for another scenario: {joined}")
        actions = checked_actions(doc["actions"], made_for, source)
        world = doc.get("world", "paper")
        if world not in WORLDS:
            raise TableError(f"{source}: world: {world!r} is not one of {', '.join(WORLDS)}")
        return cls(actions, made_for, str(doc.get("algorithm", "")), str(doc.get("objective", "")), source,
                   world)

    def speed_level(self, g: int, e: int) -> int:
        """The speed level at global location `g` with energy `e` (1 ≤ e ≤ E)."""
        sc = self.scenario
        if not 0 <= g < sc.G:
            raise ValueError(f"global location g = {g} is outside 0..{sc.G - 1}")
        if not 1 <= e <= sc.E:
            raise ValueError(f"energy e = {e} takes no decision (decisions are made for 1 ≤ e ≤ {sc.E})")
        return int(self.actions[g, e])

    def speed_level_in_cell(self, cell: int, location: int, energy: int) -> int:
        """The same, from the paper's (c, l, e)."""
        if not 0 <= location < self.scenario.L:
            raise ValueError(f"location l = {location} is outside 0..{self.scenario.L - 1}")
        return self.speed_level(cell * self.scenario.L + location, energy)
