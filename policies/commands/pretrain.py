"""`policies pretrain [--out DIR] [--only NAME ...]`: train the policies shipped in `policies/pretrained/`.

Each entry is trained with D3QL from a few fixed seeds and its budget, and the run whose greedy
policy is best by the exact figure of its objective (gain, or discounted value at the start
state) is shipped; the manifest's `seed` is that run's, and `hyperparameters.selection` says so.
The same command makes the same weights and tables again on any CPU (`created` aside).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from policies import pretrained
from policies.artifacts.artifact import write_artifact
from policies.commands import Subparsers, emit, output_dir
from policies.exact.evaluation import exact_figures
from policies.exact.solver import solve_average, solve_discounted
from policies.learn.d3ql_config import D3QLConfig, Objective
from policies.world.model import FLIGHT, PAPER, Model, World
from policies.world.scenario import load


@dataclass(frozen=True)
class Pretrained:
    scenario: str
    objective: Objective
    steps: int
    world: World = FLIGHT
    seeds: tuple[int, ...] = (0, 1, 2)
    n_envs: int = D3QLConfig.n_envs
    """Environments stepped together (tiny wants more gradient steps per slot: fewer environments)."""

    @property
    def name(self) -> str:
        return pretrained.path(self.scenario, "d3ql", self.objective, self.world).name


SHIPPED = (
    Pretrained("paper", "average", 50_000),
    Pretrained("paper", "discounted", 50_000),
    Pretrained("paper", "average", 50_000, PAPER),
    Pretrained("paper", "discounted", 50_000, PAPER),
    Pretrained("tiny", "average", 20_000, n_envs=8),
    Pretrained("tiny", "discounted", 20_000, n_envs=8),
    Pretrained("tiny", "average", 20_000, PAPER, n_envs=8),
    Pretrained("tiny", "discounted", 20_000, PAPER, n_envs=8),
)
"""What `policies/pretrained/` holds: the paper's budget (5·10^4 steps) on `paper`, in the flight world
(what the companion flies) and in the paper's (what `policies experiments` reproduces); tiny likewise."""


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("pretrain", help="train the policies shipped in policies/pretrained/",
                              description=__doc__)
    p.add_argument("--out", type=Path, default=pretrained.PRETRAINED_DIR, metavar="DIR",
                   help="where to write the artifact directories (default: the package's pretrained/)")
    p.add_argument("--only", nargs="+", metavar="NAME", choices=[e.name for e in SHIPPED],
                   help="train only these entries")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    output_dir(args.out, "--out")
    from policies.learn.d3ql import train  # torch is imported only when a network is trained

    summary: dict[str, Any] = {}
    for entry in SHIPPED:
        if args.only and entry.name not in args.only:
            continue
        scenario = load(entry.scenario)
        config = D3QLConfig(objective=entry.objective, n_envs=entry.n_envs)
        world = entry.world
        model = Model(scenario, world)
        figure = "gain" if entry.objective == "average" else "value_start"
        if entry.objective == "average":
            best = solve_average(model).gain
        else:
            best = exact_figures(scenario, solve_discounted(model).policy, world).value_start
        runs = [train(scenario, entry.steps, seed, config, world=world) for seed in entry.seeds]
        scores = [getattr(exact_figures(scenario, r.actions, world), figure) / best for r in runs]
        pick = max(range(len(runs)), key=lambda k: scores[k])
        result = runs[pick]
        hyperparameters: dict[str, Any] = config.to_dict()
        hyperparameters["gamma"] = config.average_gamma if entry.objective == "average" else scenario.gamma
        hyperparameters["selection"] = f"best of seeds {list(entry.seeds)} by exact {figure}"
        write_artifact(args.out / entry.name, scenario, result.actions, algorithm="d3ql",
                       objective=entry.objective, hyperparameters=hyperparameters, steps=result.steps,
                       seed=entry.seeds[pick], world=world, weights=dict(result.weights))
        figures = exact_figures(scenario, result.actions, world)
        summary[entry.name] = {"seed": entry.seeds[pick], "gain": figures.gain,
                               "value_start": figures.value_start, "fraction_of_optimum": scores[pick],
                               "fractions_of_all_seeds": ", ".join(f"{x:.4f}" for x in scores)}
    emit(summary, args.json)
    return 0
