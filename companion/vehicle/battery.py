"""BATTERY_STATUS → the charge left, read PX4's way and cross-checked.

PX4 counts the charge drawn (`current_consumed`, mAh) and estimates `battery_remaining` (%). The
count is the finer reading, but only against a known capacity: PX4 ships `BAT1_CAPACITY` = −1
(unknown), and a capacity set wrong makes the count wrong. So the count is used only when
`BAT1_CAPACITY` is positive *and* it agrees with `battery_remaining` within `AGREEMENT`; otherwise
the integer percent is (1 % steps), and the drain rate is not derived from the current.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

log = logging.getLogger(__name__)

AGREEMENT = 0.05
"""How far (fraction of full) the mAh count may differ from `battery_remaining` and still be used."""
PERCENT_RESOLUTION = 0.01


@dataclass(frozen=True)
class BatteryReading:
    fraction: float | None
    """Charge left in [0, 1]; None when the autopilot does not know."""
    resolution: float
    drain_per_s: float
    """Fraction per autopilot second at the reported current (0 when it cannot be derived)."""
    source: str
    """"capacity" (the mAh count), "percent" (battery_remaining) or "unknown"."""
    disagreement: float | None = None
    """|count − percent| when the count was refused for disagreeing."""


def read_battery(consumed_ah: float, percent: float, current_a: float,
                 capacity_mah: float | None) -> BatteryReading:
    """One BATTERY_STATUS (as MAVSDK gives it: Ah consumed, percent 0-100, A) against BAT1_CAPACITY."""
    by_percent = percent / 100.0 if math.isfinite(percent) and 0.0 <= percent <= 100.0 else None
    known = capacity_mah is not None and math.isfinite(capacity_mah) and capacity_mah > 0
    if known and capacity_mah is not None and math.isfinite(consumed_ah) and consumed_ah >= 0:
        by_count = 1.0 - consumed_ah * 1000.0 / capacity_mah
        if by_percent is None or abs(by_count - by_percent) <= AGREEMENT:
            drain = 0.0
            if math.isfinite(current_a) and current_a > 0:
                drain = current_a / (capacity_mah / 1000.0 * 3600.0)
            return BatteryReading(by_count, 1.0 / capacity_mah, drain, "capacity")
        if by_percent is not None:
            return BatteryReading(by_percent, PERCENT_RESOLUTION, 0.0, "percent",
                                  disagreement=abs(by_count - by_percent))
    if by_percent is not None:
        return BatteryReading(by_percent, PERCENT_RESOLUTION, 0.0, "percent")
    return BatteryReading(None, PERCENT_RESOLUTION, 0.0, "unknown")


class BatterySource:
    """One link's battery: the capacity it reads against (BAT1_CAPACITY, None until known or when
    unavailable) and which reading it comes from, said in the log once and again whenever it changes
    (both links, MAVSDK's and pymavlink's, keep one)."""

    def __init__(self) -> None:
        self.capacity_mah: float | None = None
        self.source = ""

    def read(self, consumed_ah: float, percent: float, current_a: float) -> BatteryReading:
        """`read_battery` against the capacity; a change of source is logged."""
        reading = read_battery(consumed_ah, percent, current_a, self.capacity_mah)
        if reading.source != self.source:
            self.source = reading.source
            if reading.disagreement is not None:
                log.warning("the battery's mAh count against BAT1_CAPACITY %.0f disagrees with its percent "
                            "by %.1f %%: reading the percent", self.capacity_mah or 0.0,
                            100 * reading.disagreement)
            else:
                log.info("battery read from %s", "the mAh count" if reading.source == "capacity" else
                         reading.source if reading.source == "unknown" else "battery_remaining (1 % steps)")
        return reading
