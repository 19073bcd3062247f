"""`policies train d3ql --scenario S --steps N --seed K [--objective discounted|average] --out ART`.

The progress bar shows environment steps per second and the exact gain (and, for the discounted
objective, the exact start value) of the greedy policy, evaluated every `--report-every` steps.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from policies.artifacts.artifact import write_artifact
from policies.commands import Subparsers, emit, options
from policies.commands.train import add_output_arguments, add_run_arguments, run_inputs
from policies.exact.evaluation import exact_figures
from policies.learn.d3ql_config import D3QLConfig
from policies.learn.hyperparameters import add_arguments

if TYPE_CHECKING:
    from policies.learn.d3ql import Progress


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
        "d3ql", help="deep dueling double Q-learning (paper Algorithm 1)", description=__doc__
    )
    add_run_arguments(p, seed_help="seed of simulator, network and exploration")
    p.add_argument("--report-every", type=options.integer(0, 10**10), default=0, metavar="STEPS",
                   help="evaluate the greedy policy exactly every this many steps (default: 50 times a run)")
    add_output_arguments(p)
    add_arguments(p, D3QLConfig)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    scenario, config = run_inputs(args, D3QLConfig, environments="n_envs")
    report_every = args.report_every or max(config.n_envs, args.steps // 50)
    from policies.learn.d3ql import train  # torch is imported only when a network is trained

    bar = tqdm(total=args.steps, unit="step", unit_scale=True, disable=args.no_progress, desc="d3ql")

    def show(progress: Progress) -> None:
        figures = exact_figures(scenario, progress.actions, args.world)
        shown = {"gain": f"{figures.gain:.4f}", "eps": f"{progress.epsilon:.2f}",
                 "steps/s": f"{progress.steps_per_second:,.0f}"}
        if config.objective == "discounted":
            shown["value_start"] = f"{figures.value_start:.3f}"
        bar.set_postfix(shown)
        bar.update(min(progress.steps, args.steps) - bar.n)

    result = train(scenario, args.steps, args.seed, config, report_every=report_every, on_progress=show,
                   world=args.world)
    bar.close()
    hyperparameters: dict[str, Any] = config.to_dict()
    hyperparameters["gamma"] = config.average_gamma if config.objective == "average" else scenario.gamma
    out = write_artifact(
        args.out,
        scenario,
        result.actions,
        algorithm="d3ql",
        objective=config.objective,
        hyperparameters=hyperparameters,
        steps=result.steps,
        seed=args.seed,
        world=args.world,
        weights=dict(result.weights),
    )
    summary: dict[str, Any] = {"scenario": scenario.name, "world": args.world, "algorithm": "d3ql",
                               "objective": config.objective, "steps": result.steps}
    summary.update(exact_figures(scenario, result.actions, args.world).to_dict())
    summary.update({"seconds": result.seconds, "steps_per_second": result.steps / result.seconds,
                    "artifact": str(out)})
    emit(summary, args.json)
    return 0
