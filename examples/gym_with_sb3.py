"""The Gymnasium environment `FastOrSlow-v0` with another library: Stable-Baselines3's DQN.

    python examples/gym_with_sb3.py [--scenario tiny] [--steps 2000]

The environment is the paper's model (one step = one slot, observation (c, l, e), action the speed
level). Its greedy policy is read back as a table and judged exactly, beside the optimum.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from stable_baselines3 import DQN

from policies.exact import exact_figures, solve_average
from policies.world import Model, load
from policies.world.gym_env import FastOrSlowEnv  # gymnasium: imported on its own


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="tiny")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    scenario = load(args.scenario)
    env = FastOrSlowEnv(scenario, max_episode_slots=500)
    model = DQN("MlpPolicy", env, learning_starts=min(500, args.steps // 2), seed=args.seed, verbose=0)
    model.learn(total_timesteps=args.steps)

    # The greedy action in every decision state (c, l, e), as the table the exact figures read.
    actions = np.zeros((scenario.G, scenario.E + 1), dtype=np.int64)
    for g in range(scenario.G):
        for e in range(1, scenario.E + 1):
            observation = np.array([scenario.cell_of(g), g % scenario.L, e], dtype=np.int64)
            actions[g, e] = int(model.predict(observation, deterministic=True)[0])
    gain = exact_figures(scenario, actions).gain
    optimum = solve_average(Model(scenario)).gain
    print(f"SB3 DQN, {args.steps} steps: gain {gain:.4f} = {gain / optimum:.1%} of the optimum")
    return 0


if __name__ == "__main__":
    sys.exit(main())
