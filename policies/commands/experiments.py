"""`policies experiments --out DIR [--scenario paper] [--seeds 3] [--steps 50000] [--z 5 10 ...]`.

Reproduces the paper's Fig. 2, Fig. 3 and Fig. 4 (a, b, c) as PNG files and writes `report.md`
with the paper's claims marked holds / does not hold by stated thresholds (see
`policies.study.claims`). On `paper` with the defaults it trains 3 learners × 3 seeds × 6 values
of z: about 16 minutes on 2 cores alone. `--rejudge` judges the claims of a run already in `--out`
again from its results.json and rewrites report.md, without training.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from policies.commands import SCENARIO_HELP, CommandError, Subparsers, load_scenario, options, output_dir


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("experiments", help="the paper's figures and claims, in one run",
                              description=__doc__)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="directory for PNGs and report.md")
    p.add_argument("--scenario", default="paper", help=SCENARIO_HELP)
    p.add_argument("--seeds", type=options.integer(1, 1000), default=3,
                   help="seeds 0..K-1 per learner and z (default 3)")
    p.add_argument("--steps", type=options.STEPS, default=50_000,
                   help="environment steps per run (default 50000)")
    p.add_argument("--z", type=options.CHARGING_TIME, nargs="+", default=[5.0, 10.0, 15.0, 20.0, 25.0, 30.0],
                   help="mean charging times (default 5 10 15 20 25 30; the one nearest 10 makes Fig. 2, 3)")
    p.add_argument("--curve-every", type=options.integer(1, 10**9), default=1_000, metavar="STEPS",
                   help="steps between points of the learning curves")
    p.add_argument("--rejudge", action="store_true",
                   help="judge the claims of the run already in --out again from its results.json "
                        "and rewrite report.md, without training")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from policies.study import experiments  # trains networks: imports torch

    scenario = load_scenario(args.scenario)
    output_dir(args.out, "--out")
    if args.seeds < 1 or args.steps < 1:
        raise CommandError("--seeds and --steps must be positive")
    if args.rejudge:
        if not (args.out / "results.json").is_file():
            raise CommandError(f"--rejudge: {args.out / 'results.json'} does not exist")
        results = experiments.rejudge(args.out, scenario)
    else:
        results = experiments.run(args.out, scenario, seeds=range(args.seeds), steps=args.steps,
                                  z_values=args.z, curve_every=args.curve_every,
                                  log=lambda line: print(line, file=sys.stderr))
    for claim in results["claims"]:
        print(f"{claim['verdict']:>14}: {claim['claim']} — {claim['measured']} ({claim['threshold']})")
    print(f"report: {args.out / 'report.md'}")
    return 0
