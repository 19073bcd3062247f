"""World time: the mock's world runs `speedup` times faster than the wall clock."""

from __future__ import annotations

import time


class WorldClock:
    """Seconds of world time since boot, `speedup` × the monotonic wall clock."""

    def __init__(self, speedup: float = 1.0) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be positive, got {speedup!r}")
        self.speedup = speedup
        self._wall0 = time.monotonic()
        # Unix time at boot, so that SYSTEM_TIME's unix clock advances with world time.
        self.unix_at_boot = time.time()

    def wall(self) -> float:
        """Wall seconds since boot."""
        return time.monotonic() - self._wall0

    def now(self) -> float:
        """World seconds since boot."""
        return self.wall() * self.speedup

    def boot_ms(self) -> int:
        return int(self.now() * 1000.0)

    def unix_usec(self) -> int:
        return int((self.unix_at_boot + self.now()) * 1e6)

    def wall_seconds(self, world_s: float) -> float:
        """How long `world_s` world seconds last on the wall clock."""
        return world_s / self.speedup
