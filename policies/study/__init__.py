"""Studies over the world and the learners: comparisons with seed statistics, the paper's claims,
renewal-reward gains with intervals, generated scenarios. The modules `claims` and `compare` are named after
their main function: import that from the module.

`policies.study.experiments` (torch, matplotlib) is imported on its own."""

from policies.study.renewal_reward import GainEstimate, renewal_reward_gain
from policies.study.seed_statistics import Estimate, bootstrap_iqm, iqm

__all__ = [
    "Estimate", "GainEstimate", "bootstrap_iqm", "iqm", "renewal_reward_gain",
]
