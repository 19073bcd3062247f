"""Policies shipped with the package: artifact directories `<scenario>-<algorithm>-<objective>/`
(made in the flight world: what the companion flies) and `<...>-paper-world/` (made in the paper's
abstract world, for reproducing the paper).

Each is a policy artifact (`policies.artifacts.artifact`), read with `read_artifact(path(...), scenario)`
so that it is refused for any other world.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PRETRAINED_DIR", "available", "path"]

PRETRAINED_DIR = Path(__file__).resolve().parent


def path(scenario_name: str, algorithm: str = "d3ql", objective: str = "average",
         world: str = "flight") -> Path:
    """Where the shipped artifact for this scenario, algorithm, objective and world lives (may not exist)."""
    suffix = "" if world == "flight" else f"-{world}-world"
    return PRETRAINED_DIR / f"{scenario_name}-{algorithm}-{objective}{suffix}"


def available() -> list[str]:
    """Names of the shipped artifacts (directories holding a manifest)."""
    return sorted(p.name for p in PRETRAINED_DIR.iterdir() if (p / "manifest.json").is_file())
