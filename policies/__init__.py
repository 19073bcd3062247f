"""The policies: the paper's world and its exact answers, the learners, the artifacts they write.

- `world/`: scenario, model, route, simulator, Gymnasium env;
- `exact/`: solver, exact evaluation, baselines;
- `learn/`: Q-learning, D3QL;
- `artifacts/`: artifact directories, table exports, `TablePolicy`;
- `estimate/`, `adapt/`: the world estimated from a flight, re-planned from it;
- `study/`: comparisons, experiments, claims;
- `commands/`, `cli`: the `policies` command line; `pretrained/`: the shipped policies.
"""

__all__ = [
    "adapt", "artifacts", "cli", "commands", "estimate", "exact", "learn", "pretrained", "study", "world",
]
