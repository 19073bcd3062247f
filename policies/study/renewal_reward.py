"""The gain of a flight from its battery cycles: a renewal-reward ratio and its 95 % interval.

A flight under a stationary policy renews itself at every return to the route on a fresh battery:
its battery cycles (slots on the route, then the depleted slot and the slots away) are i.i.d., so
the long-run reward per slot is E[reward per cycle] / E[slots per cycle] (the renewal-reward
theorem), estimated by R = ΣY_i / ΣT_i over the n cycles flown: the realized gain itself.

The interval is the regenerative method's (Crane & Iglehart), by the delta method: with the
residuals D_i = Y_i − R·T_i, the standard error of R is s_D / (T̄·√n), s_D the sample standard
deviation of D (n − 1 in the denominator), and the interval is R ± t·se with t the 0.975 quantile of
Student's t with n − 1 degrees of freedom (for the few cycles a flight has, wider than 1.96 and
honest about it). Fewer than two cycles have no interval.

Its coverage is measured, not assumed (tests/policies/test_renewal_reward.py, cycles like paper's:
40 route slots, 28 slots of transit, a geometric swap of mean 10): 90–91 % at 10 cycles, 92 % at 20,
94 % at 100. The misses are mostly above: the swap time is skewed, and a run of short swaps makes
short cycles and a high R. Widened by 1 % of R, as issue 9's check is, it covers 94 % at 10 cycles.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

CONFIDENCE = 0.95


@dataclass(frozen=True)
class BatteryCycle:
    """One battery cycle as flown: from a start on the route (the first decision, or the return
    after a swap) to the next, the depleted slot counted away."""

    route_slots: int
    away_slots: int
    reward: float
    packets: int

    @property
    def slots(self) -> int:
        return self.route_slots + self.away_slots


@dataclass(frozen=True)
class GainEstimate:
    gain: float
    """R = Σ reward / Σ slots over the cycles."""
    ci95: tuple[float, float] | None
    """The regenerative method's 95 % interval; None with fewer than two cycles."""
    cycles: int

    @property
    def half_width(self) -> float | None:
        return None if self.ci95 is None else (self.ci95[1] - self.ci95[0]) / 2.0

    @property
    def half_width_fraction(self) -> float | None:
        """Half-width relative to the gain (0.05: ±5 %)."""
        hw = self.half_width
        return None if hw is None or self.gain == 0 else hw / abs(self.gain)

    def contains(self, value: float, widen_fraction: float = 0.0) -> bool:
        """`value` lies in the interval widened by `widen_fraction` of the gain on each side."""
        if self.ci95 is None:
            return False
        pad = widen_fraction * abs(self.gain)
        return self.ci95[0] - pad <= value <= self.ci95[1] + pad


def renewal_reward_gain(cycles: Sequence[BatteryCycle]) -> GainEstimate:
    """The gain per slot of `cycles` with its 95 % interval (module docstring)."""
    n = len(cycles)
    slots = sum(c.slots for c in cycles)
    if n == 0 or slots == 0:
        return GainEstimate(0.0, None, n)
    gain = sum(c.reward for c in cycles) / slots
    if n < 2:
        return GainEstimate(gain, None, n)
    mean_slots = slots / n
    residuals = [c.reward - gain * c.slots for c in cycles]
    s2 = sum(d * d for d in residuals) / (n - 1)
    half = student_t_quantile(0.5 + CONFIDENCE / 2.0, n - 1) * math.sqrt(s2) / (mean_slots * math.sqrt(n))
    return GainEstimate(gain, (gain - half, gain + half), n)


@functools.lru_cache(maxsize=256)
def student_t_quantile(p: float, dof: int) -> float:
    """The p-quantile (p in (0.5, 1)) of Student's t with `dof` degrees of freedom."""
    if not 0.5 < p < 1.0 or dof < 1:
        raise ValueError(f"student_t_quantile: p = {p} must lie in (0.5, 1), dof = {dof} at least 1")
    low, high = 0.0, 1.0
    while _t_cdf(high, dof) < p:
        high *= 2.0
    for _ in range(60):
        mid = (low + high) / 2.0
        if _t_cdf(mid, dof) < p:
            low = mid
        else:
            high = mid
    return (low + high) / 2.0


def _t_cdf(x: float, dof: int) -> float:
    """P(T ≤ x) for x ≥ 0: ½ + the density's integral over [0, x] (Simpson's rule)."""
    nu = float(dof)
    log_norm = math.lgamma((nu + 1) / 2) - math.lgamma(nu / 2) - 0.5 * math.log(nu * math.pi)

    def density(t: float) -> float:
        return math.exp(log_norm - (nu + 1) / 2 * math.log1p(t * t / nu))

    steps = 2000
    h = x / steps
    total = density(0.0) + density(x)
    for i in range(1, steps):
        total += (4.0 if i % 2 else 2.0) * density(i * h)
    return 0.5 + total * h / 3.0
