"""The reconnect backoff every MQTT client of the companion and the ground uses."""

from __future__ import annotations

import random
from dataclasses import dataclass


@dataclass
class Backoff:
    """Exponential reconnect delays with jitter: first, first·2, … up to `longest` seconds."""

    first: float = 0.2
    longest: float = 5.0
    _next: float = 0.0

    def delay(self) -> float:
        """The pause before the next attempt (and doubles the one after)."""
        current = self._next or self.first
        self._next = min(current * 2.0, self.longest)
        # Jitter keeps several clients of one process from hammering a broker that comes back in step.
        return current * random.uniform(0.8, 1.2)

    def reset(self) -> None:
        """After a connection that worked: the next outage starts again from `first`."""
        self._next = 0.0
