"""`policies export ARTIFACT --format FORMAT --out FILE`: write a policy for other runtimes.

Formats are looked up in `EXPORT_FORMATS` (format → "module:function"), imported only when
asked for, so that `table` never imports torch. A function takes `(artifact, out_path)` and
returns the path written.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from policies.artifacts.artifact import PolicyArtifact, read_artifact
from policies.commands import (
    SCENARIO_HELP,
    CommandError,
    Subparsers,
    add_world_argument,
    emit,
    load_scenario,
    output_file,
)

EXPORT_FORMATS: dict[str, str] = {
    "table": "policies.artifacts.table:write_table",
    "torchscript": "policies.artifacts.torch_export:write_torchscript",
    "onnx": "policies.artifacts.torch_export:write_onnx",
}


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("export", help="write a policy artifact in another format", description=__doc__)
    p.add_argument("artifact", metavar="ARTIFACT", help="a policy artifact directory")
    p.add_argument("--format", required=True, choices=sorted(EXPORT_FORMATS))
    p.add_argument("--out", required=True, metavar="FILE", help="where to write")
    p.add_argument("--scenario", help=f"{SCENARIO_HELP}; refuse the artifact unless made for it")
    add_world_argument(p, "; refuse the artifact unless made in it (default: any; the export records it)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=run)


def exporter(name: str) -> Callable[[PolicyArtifact, str | Path], Path]:
    module, _, function = EXPORT_FORMATS[name].partition(":")
    found: Callable[[PolicyArtifact, str | Path], Path] = getattr(importlib.import_module(module), function)
    return found


def run(args: argparse.Namespace) -> int:
    wanted = load_scenario(args.scenario) if args.scenario else None
    artifact = read_artifact(args.artifact, wanted)
    if args.world is not None and artifact.world != args.world:
        raise CommandError(f"{args.artifact}: made in the {artifact.world} world, not the {args.world} world")
    out = output_file(args.out, "--out")
    written = exporter(args.format)(artifact, out)
    result: dict[str, Any] = {"format": args.format, "out": str(written), "algorithm": artifact.algorithm,
                              "world": artifact.world}
    emit(result, args.json)
    return 0
