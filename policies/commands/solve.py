"""`policies solve SCENARIO --objective {discounted,average} [--world W] [--out ARTIFACT] [--json]`."""

from __future__ import annotations

import argparse
import time
from typing import Any

from policies.artifacts.artifact import write_artifact
from policies.commands import (
    SCENARIO_HELP,
    CommandError,
    Subparsers,
    add_world_argument,
    emit,
    load_scenario,
    options,
    output_dir,
)
from policies.exact.evaluation import exact_figures, model_of
from policies.exact.solver import solve_average, solve_discounted


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("solve", help="the exact optimum of a scenario", description=__doc__)
    p.add_argument("scenario", metavar="SCENARIO", help=SCENARIO_HELP)
    p.add_argument("--objective", choices=("discounted", "average"), required=True)
    p.add_argument(
        "--gamma", type=options.number(0.0, 1.0, high_open=True),
        help="discount for --objective discounted (default: the scenario's)",
    )
    add_world_argument(p)
    p.add_argument("--out", metavar="ARTIFACT", help="write the optimal policy as an artifact directory")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.gamma is not None and args.objective != "discounted":
        raise CommandError("--gamma applies to --objective discounted only")
    if args.gamma is not None and not 0.0 <= args.gamma < 1.0:
        raise CommandError(f"--gamma: expected a discount in [0, 1), got {args.gamma}")
    if args.out:
        output_dir(args.out, "--out")
    model = model_of(scenario, args.world)
    start = time.perf_counter()
    result: dict[str, Any] = {"scenario": scenario.name, "world": args.world, "objective": args.objective}
    if args.objective == "discounted":
        disc = solve_discounted(model, args.gamma)
        seconds = time.perf_counter() - start
        policy, iterations = disc.policy, disc.iterations
        result["gamma"] = disc.gamma
        hyper: dict[str, Any] = {"gamma": disc.gamma, "method": "policy iteration"}
    else:
        avg = solve_average(model)
        seconds = time.perf_counter() - start
        policy, iterations = avg.policy, avg.iterations
        hyper = {"method": "policy iteration (multichain, Howard)"}
    figures = exact_figures(scenario, policy, args.world)
    result.update(figures.to_dict())
    if args.objective == "discounted" and args.gamma is not None:
        # value_start is with the scenario's γ; the solver's own γ gives this one.
        result["value_start_solver_gamma"] = float(disc.values[model.start_state])
    result.update({"seconds": seconds, "iterations": iterations, "states": model.n_states})
    if args.out:
        out = write_artifact(
            args.out,
            scenario,
            policy,
            algorithm=f"exact-{args.objective}",
            objective=args.objective,
            hyperparameters=hyper,
            steps=None,
            seed=None,
            world=args.world,
        )
        result["artifact"] = str(out)
    emit(result, args.json)
    return 0
