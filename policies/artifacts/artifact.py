"""Policy artifacts: the one versioned format every way of making a policy writes.

An artifact is a directory:

- `manifest.json`: `format` ("fast-or-slow/policy"), `format_version` (1), the full `scenario`
  (`Scenario.to_dict()`) and its `scenario_fingerprint`, the `world` it was made in ("flight" or
  "paper"; absent in artifacts older than the flight world, which were all "paper"), `algorithm`, `objective`,
  `hyperparameters`, `steps`, `seed`, `created` (ISO 8601, UTC), `files` (SHA-256 of each data
  file) and `figures` (the exact figures of the greedy policy, `policies.exact.evaluation`);
- `policy.npz`: the array `actions` (int, shape (G, E+1), `actions[g, e]` the speed level at global
  location g with energy e; e = 0 unused) and, for networks, one array `weights.<param name>` per
  weight. It is written with numpy and read with `allow_pickle=False`: no pickles, ever.

Reading checks the format and version, every checksum, the recorded scenario and, when the caller
says which world it flies, that the artifact was made for exactly that world.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from policies.exact.evaluation import exact_figures, model_of
from policies.exact.policy_check import PolicyError, check_policy
from policies.io.bounded_read import InputFileError, check_regular_file, read_json_file
from policies.io.finite_json import dumps_finite
from policies.world.model import DEFAULT_WORLD, WORLDS, IntArray, World
from policies.world.scenario import Scenario, ScenarioError, from_dict

FORMAT = "fast-or-slow/policy"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
POLICY_FILE = "policy.npz"
WEIGHTS_PREFIX = "weights."
OBJECTIVES = ("discounted", "average")
MAX_MANIFEST_BYTES = 4 << 20
MAX_POLICY_BYTES = 256 << 20
"""`policy.npz` on disk and each array in it, unpacked (a zip bomb is refused before it is inflated)."""
_MANIFEST_KEYS = (
    "format",
    "format_version",
    "scenario",
    "scenario_fingerprint",
    "algorithm",
    "objective",
    "hyperparameters",
    "steps",
    "seed",
    "created",
    "files",
    "figures",
)


class ArtifactError(ValueError):
    """A policy artifact cannot be written or used; the message says what is wrong and where."""


@dataclass(frozen=True)
class PolicyArtifact:
    manifest: dict[str, Any]
    actions: IntArray
    """The greedy speed level of every state, shape (G, E+1)."""
    weights: dict[str, NDArray[Any]] = field(default_factory=dict)
    """Network weights by parameter name (empty for tabular policies)."""
    scenario: Scenario | None = None
    """The world the artifact was made for, rebuilt from its manifest."""
    path: Path | None = None

    @property
    def algorithm(self) -> str:
        return str(self.manifest["algorithm"])

    @property
    def objective(self) -> str:
        return str(self.manifest["objective"])

    @property
    def world(self) -> World:
        """The world the policy was made in (artifacts from before the flight world: "paper")."""
        world: World = self.manifest.get("world", "paper")
        return world


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def write_artifact(
    path: str | Path,
    scenario: Scenario,
    actions: IntArray,
    *,
    algorithm: str,
    objective: str,
    hyperparameters: dict[str, Any],
    steps: int | None,
    seed: int | None,
    world: World = DEFAULT_WORLD,
    weights: dict[str, NDArray[Any]] | None = None,
) -> Path:
    """Write the artifact directory `path` (created if needed, its two files replaced) and return it."""
    out = Path(path)
    if world not in WORLDS:
        raise ArtifactError(f"{out}: world {world!r} is not one of {', '.join(WORLDS)}")
    if objective not in OBJECTIVES:
        raise ArtifactError(f"{out}: objective {objective!r} is not one of {', '.join(OBJECTIVES)}")
    if not algorithm:
        raise ArtifactError(f"{out}: algorithm must be named")
    try:
        table = check_policy(model_of(scenario, world), actions)
    except PolicyError as exc:
        raise ArtifactError(f"{out}: {exc}") from None
    try:
        hyper_json = json.loads(json.dumps(hyperparameters, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise ArtifactError(f"{out}: hyperparameters must be plain, finite JSON data ({exc})") from None
    arrays = _arrays(out, table, weights or {})
    figures = exact_figures(scenario, table, world).to_dict()
    if out.exists() and not out.is_dir():
        raise ArtifactError(f"{out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        policy_file = out / POLICY_FILE
        _atomic_write(policy_file, lambda f: np.savez(f, allow_pickle=False, **arrays))
        manifest = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "scenario": scenario.to_dict(),
            "scenario_fingerprint": scenario.fingerprint(),
            "world": world,
            "algorithm": algorithm,
            "objective": objective,
            "hyperparameters": hyper_json,
            "steps": steps,
            "seed": seed,
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "files": {POLICY_FILE: sha256_of(policy_file)},
            "figures": figures,
        }
        text = dumps_finite(manifest, indent=2) + "\n"
        _atomic_write(out / MANIFEST, lambda f: f.write(text.encode()))
    except OSError as exc:
        raise ArtifactError(f"{out}: cannot write the artifact ({exc.strerror or exc})") from None
    return out


def _arrays(out: Path, table: IntArray, weights: dict[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
    """What `policy.npz` holds: the table and each weight under `weights.<name>`, numeric only."""
    arrays: dict[str, NDArray[Any]] = {"actions": table}
    for name, value in weights.items():
        array = np.asarray(value)
        if array.dtype == object:
            raise ArtifactError(f"{out}: weight {name!r} is not a numeric array")
        arrays[WEIGHTS_PREFIX + name] = array
    return arrays


def _atomic_write(target: Path, write: Any) -> None:
    """Write through a temporary file in the same directory, so readers never see half a file."""
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        Path(tmp).replace(target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_artifact(path: str | Path, scenario: Scenario | None = None) -> PolicyArtifact:
    """Read and check an artifact; with `scenario`, refuse it unless it was made for that world."""
    where = Path(path)
    if not where.is_dir():
        raise ArtifactError(
            f"{where}: not a policy artifact (expected a directory with {MANIFEST} and {POLICY_FILE})"
        )
    manifest = _read_manifest(where)
    for name, recorded in manifest["files"].items():
        file = where / name
        if not isinstance(name, str) or Path(name).name != name or name in (".", "..") or not file.exists():
            raise ArtifactError(f"{where}: file {name!r} named in the manifest is missing")
        try:
            check_regular_file(file, MAX_POLICY_BYTES)
        except InputFileError as exc:
            raise ArtifactError(str(exc)) from None
        actual = sha256_of(file)
        if actual != recorded:
            raise ArtifactError(
                f"{where}: checksum mismatch for {name}: manifest says sha256 {recorded}, file has {actual}"
            )
    if POLICY_FILE not in manifest["files"]:
        raise ArtifactError(f"{where}: {MANIFEST}: files: expected a checksum for {POLICY_FILE}")

    try:
        made_for = from_dict(manifest["scenario"], source=f"{where / MANIFEST} scenario")
    except ScenarioError as exc:
        raise ArtifactError(str(exc)) from None
    if made_for.fingerprint() != manifest["scenario_fingerprint"]:
        raise ArtifactError(
            f"{where}: {MANIFEST}: scenario_fingerprint does not match the scenario it records"
        )
    if scenario is not None:
        differences = scenario_differences(made_for.to_dict(), scenario.to_dict())
        if differences:
            raise ArtifactError(f"{where}: made for another scenario: {'; '.join(differences)}")

    actions, weights = _read_arrays(where / POLICY_FILE)
    try:
        table = check_policy(model_of(made_for, manifest.get("world", "paper")), actions)
    except PolicyError as exc:
        raise ArtifactError(f"{where / POLICY_FILE}: {exc}") from None
    return PolicyArtifact(manifest, table, weights, scenario or made_for, where)


def _read_manifest(where: Path) -> dict[str, Any]:
    file = where / MANIFEST
    manifest = read_json_file(file, MAX_MANIFEST_BYTES, what="manifest", error=ArtifactError,
                              missing=f"{where}: not a policy artifact ({MANIFEST} is missing)")
    if not isinstance(manifest, dict):
        raise ArtifactError(f"{file}: expected a JSON object")
    if manifest.get("format") != FORMAT:
        raise ArtifactError(f"{file}: unknown format {manifest.get('format')!r} (expected {FORMAT!r})")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise ArtifactError(
            f"{file}: unsupported format_version {manifest.get('format_version')!r} "
            f"(this version reads {FORMAT_VERSION})"
        )
    for key in _MANIFEST_KEYS:
        if key not in manifest:
            raise ArtifactError(f"{file}: missing key {key!r}")
    if not isinstance(manifest["files"], dict):
        raise ArtifactError(f"{file}: files: expected an object of file name → sha256")
    if not isinstance(manifest["scenario"], dict):
        raise ArtifactError(f"{file}: scenario: expected an object")
    if not isinstance(manifest["algorithm"], str) or not 0 < len(manifest["algorithm"]) <= 100:
        raise ArtifactError(f"{file}: algorithm: expected a name of 1 to 100 characters")
    if manifest["objective"] not in OBJECTIVES:
        raise ArtifactError(f"{file}: objective: expected one of {', '.join(OBJECTIVES)}, "
                            f"got {manifest['objective']!r}")
    if not isinstance(manifest["scenario_fingerprint"], str):
        raise ArtifactError(f"{file}: scenario_fingerprint: expected a string")
    if manifest.get("world", "paper") not in WORLDS:
        raise ArtifactError(f"{file}: world: {manifest['world']!r} is not one of {', '.join(WORLDS)}")
    return manifest


def _read_arrays(file: Path) -> tuple[NDArray[Any], dict[str, NDArray[Any]]]:
    try:
        with zipfile.ZipFile(file) as archive:
            unpacked = sum(member.file_size for member in archive.infolist())
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ArtifactError(f"{file}: not a numpy archive ({exc})") from None
    if unpacked > MAX_POLICY_BYTES:
        raise ArtifactError(f"{file}: the arrays would unpack to {unpacked:,} bytes, beyond the limit of "
                            f"{MAX_POLICY_BYTES:,}")
    try:
        with np.load(file, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    # Whatever a damaged archive raises inside numpy or zipfile (BadZipFile, EOFError, a bad CRC,
    # a header that lies about the shape), it is a file we cannot read, said in one line.
    except Exception as exc:
        raise ArtifactError(f"{file}: cannot read the arrays ({type(exc).__name__}: {exc})") from None
    if "actions" not in arrays:
        raise ArtifactError(f"{file}: missing the array 'actions'")
    weights = {}
    for name, array in arrays.items():
        if name == "actions":
            continue
        if not name.startswith(WEIGHTS_PREFIX):
            raise ArtifactError(f"{file}: unexpected array {name!r} (expected 'actions' and 'weights.*')")
        if not np.issubdtype(array.dtype, np.floating) or not np.isfinite(array).all():
            raise ArtifactError(f"{file}: array {name!r} must hold finite floating-point weights")
        weights[name[len(WEIGHTS_PREFIX) :]] = array
    return arrays["actions"], weights


def scenario_differences(artifact: Any, scenario: Any, prefix: str = "") -> list[str]:
    """Every key where the artifact's scenario and the given one differ, as `key: artifact X, scenario Y`."""
    if isinstance(artifact, dict) and isinstance(scenario, dict):
        out: list[str] = []
        for key in sorted(set(artifact) | set(scenario)):
            out += scenario_differences(artifact.get(key), scenario.get(key), f"{prefix}{key}.")
        return out
    if artifact != scenario:
        return [f"{prefix.rstrip('.')}: artifact {artifact!r}, scenario {scenario!r}"]
    return []

