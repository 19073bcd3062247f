"""D3QL's hyperparameters, in one typed place: the defaults, the `policies train d3ql` flags
(`policies.learn.hyperparameters`), and what is written into the artifact's manifest.

Kept apart from `policies.learn.d3ql` so that the command line can offer the flags without importing
torch (a `policies export --format table` never loads it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

from policies.learn.hyperparameters import Range, check_ranges

Objective = Literal["discounted", "average"]


@dataclass(frozen=True)
class D3QLConfig:
    """Everything that shapes a D3QL run; written whole into the artifact's manifest."""

    objective: Objective = "discounted"
    """'discounted' (the paper: the scenario's `learning.gamma`) or 'average' (long-run gain)."""
    n_envs: int = 16
    """Environments stepped together; each slot of each one is one environment step."""
    hidden: int = 128
    """Width of each of the two hidden layers of the shared trunk."""
    buffer_size: int = 10_000
    """Capacity of the uniform replay buffer, in transitions."""
    batch_size: int = 128
    """Transitions per gradient step, drawn uniformly from the buffer."""
    learning_rate: float = 3e-3
    """Adam step size at the start of learning."""
    learning_rate_final: float = 1e-4
    """Adam step size at the end of the run (geometric decay in between)."""
    target_update_interval: int = 100
    """I: environment steps between copies of the online network into the target network."""
    epsilon_start: float = 1.0
    """Probability of a random speed level at the start."""
    epsilon_end: float = 0.01
    """Probability of a random speed level after exploration has decayed."""
    exploration_fraction: float = 0.5
    """Fraction of the run over which epsilon decays linearly from start to end."""
    learning_starts: int = 1_000
    """Environment steps of random flight before the first gradient step."""
    updates_per_iteration: int = 1
    """Discounted objective: gradient steps per iteration (one iteration: every environment one slot)."""
    center_rewards: bool = True
    """Subtract the reward rate of the experience so far from every slot's reward (policy-invariant)."""
    pool_away_periods: bool = True
    """Value an away period by the mean discount of all those seen (the swap ignores where it began)."""
    average_gamma: float = 0.99
    """Average objective only: the discount standing in for the long-run average (see module doc)."""
    average_updates_per_iteration: int = 8
    """Average objective only: gradient steps per iteration (more replay per slot; the budget stays slots)."""
    restart_every: int = 100
    """Discounted objective: slots between restarts of each environment at (0, E), staggered, at its
    next decision (0: never); the start value rests on first-battery states flown only from (0, E)."""
    average_restart_every: int = 0
    """Average objective only: `restart_every` for the gain, which the recurrent cycle decides (0: never)."""
    grad_clip: float = 10.0
    """Maximum gradient norm per step (0: no clipping)."""
    torch_threads: int = 1
    """CPU threads for torch; one is fastest for a network this small."""

    def __post_init__(self) -> None:
        check_ranges(self, D3QL_RANGES)

    def with_overrides(self, **changes: Any) -> D3QLConfig:
        fields = asdict(self)
        unknown = set(changes) - set(fields)
        if unknown:
            raise ValueError(f"unknown D3QL hyperparameter(s): {', '.join(sorted(unknown))}")
        fields.update(changes)
        return D3QLConfig(**fields)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


D3QL_RANGES = {
    "n_envs": Range(1, 4096),
    "hidden": Range(1, 4096),
    "buffer_size": Range(1, 10**7),
    "batch_size": Range(1, 65_536),
    "learning_rate": Range(0.0, 1.0, low_open=True),
    "learning_rate_final": Range(0.0, 1.0, low_open=True),
    "target_update_interval": Range(1, 10**9),
    "epsilon_start": Range(0.0, 1.0),
    "epsilon_end": Range(0.0, 1.0),
    "exploration_fraction": Range(0.0, 1.0, low_open=True),
    "learning_starts": Range(0, 10**10),
    "updates_per_iteration": Range(1, 1000),
    "average_gamma": Range(0.0, 1.0, high_open=True),
    "average_updates_per_iteration": Range(1, 1000),
    "restart_every": Range(0, 10**9),
    "average_restart_every": Range(0, 10**9),
    "grad_clip": Range(0.0, 1e9),
    "torch_threads": Range(1, 256),
}
"""Every numeric field's admissible values (`check_ranges`)."""
