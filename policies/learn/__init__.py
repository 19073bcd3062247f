"""The learners: tabular Q-learning and D3QL's configuration, their hyperparameters as CLI flags.

`policies.learn.d3ql` (torch) is imported on its own."""

from policies.learn.d3ql_config import D3QLConfig
from policies.learn.hyperparameters import add_arguments, from_arguments
from policies.learn.qlearning import QLearningConfig, QLearningResult

__all__ = [
    "D3QLConfig", "QLearningConfig", "QLearningResult", "add_arguments", "from_arguments",
]
