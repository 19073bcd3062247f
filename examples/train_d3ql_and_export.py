"""Train D3QL on a scenario, write the artifact, export it as a table and fly-check it with numpy alone.

    python examples/train_d3ql_and_export.py [--scenario tiny] [--steps 3000] [--out out/example]

The table export is what the companion flies: `TablePolicy` reads it (or the artifact) with numpy
alone, and refuses it for any other world.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from policies.artifacts import TablePolicy, read_artifact, write_artifact, write_table
from policies.exact import exact_figures, solve_average
from policies.learn import D3QLConfig
from policies.learn.d3ql import train  # torch: imported on its own
from policies.world import Model, load


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="tiny")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/example"))
    args = parser.parse_args(argv)

    scenario = load(args.scenario)
    config = D3QLConfig(objective="average", learning_starts=min(1000, args.steps // 2))
    result = train(scenario, args.steps, args.seed, config)
    artifact = write_artifact(args.out / f"{scenario.name}-d3ql-average", scenario, result.actions,
                              algorithm="d3ql", objective="average", hyperparameters=config.to_dict(),
                              steps=result.steps, seed=args.seed, weights=dict(result.weights))
    table = write_table(read_artifact(artifact, scenario), args.out / f"{scenario.name}-d3ql-average.json")

    policy = TablePolicy.load(table, scenario)
    optimum = solve_average(Model(scenario)).gain
    gain = exact_figures(scenario, policy.actions).gain
    print(f"{result.steps} steps in {result.seconds:.1f} s: "
          f"gain {gain:.4f} = {gain / optimum:.1%} of the optimum")
    print(f"artifact {artifact}\ntable    {table}")
    print(f"speed level at g = 0, e = E: {policy.speed_level(0, scenario.E)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
