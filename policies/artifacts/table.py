"""The table export: a policy as plain JSON, for flying it without numpy archives.

`{"format": "fast-or-slow/policy-table", "format_version": 1, "scenario": {...},
"scenario_fingerprint": ..., "world": "flight" | "paper", "algorithm": ..., "objective": ...,
"source_sha256": ...,
"actions_sha256": ..., "actions": [[...], ...]}` with `actions[g][e]` the speed level at global
location `g` (= cell·L + location) with energy `e`, `0 ≤ e ≤ E` (entry `e = 0` unused, 0).
`actions_sha256` is the SHA-256 of the compact JSON of `actions`
(`policies.artifacts.table_policy` checks it).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from policies.artifacts.artifact import POLICY_FILE, ArtifactError, PolicyArtifact
from policies.io.finite_json import dumps_finite

TABLE_FORMAT = "fast-or-slow/policy-table"
TABLE_FORMAT_VERSION = 1


def actions_checksum(actions: list[list[int]]) -> str:
    """SHA-256 of the compact JSON of the table (what `policies.artifacts.table_policy` checks on loading)."""
    return hashlib.sha256(json.dumps(actions, separators=(",", ":")).encode()).hexdigest()


def table_document(artifact: PolicyArtifact) -> dict[str, Any]:
    assert artifact.scenario is not None
    return {
        "format": TABLE_FORMAT,
        "format_version": TABLE_FORMAT_VERSION,
        "scenario": artifact.scenario.to_dict(),
        "scenario_fingerprint": artifact.scenario.fingerprint(),
        "world": artifact.world,
        "algorithm": artifact.algorithm,
        "objective": artifact.objective,
        "source_sha256": artifact.manifest["files"][POLICY_FILE],
        "figures": artifact.manifest["figures"],
        "actions_sha256": actions_checksum(artifact.actions.tolist()),
        "actions": artifact.actions.tolist(),
    }


def write_table(artifact: PolicyArtifact, out: str | Path) -> Path:
    path = Path(out)
    try:
        path.write_text(dumps_finite(table_document(artifact)) + "\n", encoding="utf-8")
    except OSError as exc:
        raise ArtifactError(f"{path}: cannot write the table ({exc.strerror or exc})") from None
    return path
