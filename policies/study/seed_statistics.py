"""Figures over several seeds: the interquartile mean and a bootstrap confidence interval of it.

The interquartile mean (IQM, Agarwal et al. 2021, "Deep RL at the edge of the statistical
precipice") is the mean of the middle half of the runs: robust to one lucky or unlucky seed,
less noisy than the median. Its interval is a percentile bootstrap over the seeds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def iqm(values: Sequence[float]) -> float:
    """Mean of the middle half: drop the lowest and the highest quarter (rounded down) of the runs."""
    x = np.sort(np.asarray(values, dtype=float))
    if len(x) == 0:
        raise ValueError("iqm of no values")
    cut = math.floor(len(x) * 0.25)
    return float(x[cut : len(x) - cut].mean())


@dataclass(frozen=True)
class Estimate:
    iqm: float
    ci_low: float
    ci_high: float
    runs: int

    def __str__(self) -> str:
        return f"{self.iqm:.4f} [{self.ci_low:.4f}, {self.ci_high:.4f}]"


def bootstrap_iqm(values: Sequence[float], *, confidence: float = 0.95, resamples: int = 2_000,
                  seed: int = 0) -> Estimate:
    """IQM of `values` with a percentile-bootstrap interval (resampling the runs with replacement)."""
    x = np.asarray(values, dtype=float)
    rng = np.random.default_rng(seed)
    samples = rng.choice(x, size=(resamples, len(x)), replace=True)
    samples.sort(axis=1)
    cut = math.floor(len(x) * 0.25)
    stats = samples[:, cut : len(x) - cut].mean(axis=1)
    tail = (1 - confidence) / 2
    low, high = np.quantile(stats, [tail, 1 - tail])
    return Estimate(iqm(x.tolist()), float(low), float(high), len(x))
