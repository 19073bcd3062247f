"""What a flight tells about the world it flies: p per cell, the time away, the energy per level.

One estimator, fed one slot-log record at a time (JSON lines of the companion's slot log; see
docs/adaptive.md), used online by the companion (`companion fly --adapt`) and offline by
`policies calibrate`: the same records in the same order give the same estimates, bit for bit.

- **p per cell**: Beta–Binomial. A slot flown over cell c with K_c nodes is K_c Bernoulli trials,
  its d packets the successes; the posterior is Beta(α₀ + Σd, β₀ + Σ(K_c − d)). Point estimate:
  the posterior mean; interval: the equal-tailed credible interval.
- **time away** (slots from the depleted slot to the slot the route resumes, per charge), and the
  **swap time** it holds: the time away less what the world states for the flight out and back
  from where the UAV left (`away_overhead`: in the flight world `out_slots[g] + back_slots[g]`; in
  the paper's world 1, the depleted slot; either way the swap time is the world's z), and
  **energy per slot at each speed level** (the drop of the energy reading over one slot flown at
  that level): running means with a normal-approximation interval over the samples.

Bad data never enters an estimate; each rejected record is counted under its reason
(`Estimates.excluded`):
- a slot whose packets are known incomplete (`complete: false`: the collector was not subscribed
  throughout, e.g. a broker outage hid packets) — excluded, not counted as zero packets;
- a slot that starts at a cell boundary: the position measured at its start lies in another cell
  than the slot's, or within `boundary_m` of a boundary (a speed change's ramp puts the vehicle up
  to ~3 m off the location centre the model says, docs/flight-world.md), so which cell's nodes it
  hears is not known — excluded whatever its packets (a slot over the neighbour's empty cell would
  otherwise look like a clean zero of this one; the check below cannot see it);
- a slot with packets from another cell than the one the companion read (its cell was wrong);
- a slot off the band where the nodes are heard (cross-track beyond `band_m`, or an off-route fault);
- more packets than the cell has nodes; an energy reading that rose or whose battery was unknown;
- the slot before a depletion (the reading is clipped at 0).
A cell with no slots yet keeps its prior: its estimate is the prior mean, its interval the prior's.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from statistics import NormalDist
from typing import Any

from policies.estimate.beta import beta_quantile
from policies.exact.evaluation import model_of
from policies.world.model import FLIGHT, PAPER, World, check_world
from policies.world.scenario import Scenario

PACKETS_KIND = "packets"
"""Kind of the slot-log record that carries a slot's packet count (written a few slots later)."""

DEFAULT_BAND_M = 3.0
"""Cross-track distance within which the mock's nodes are heard (sitl_mock DEFAULT_OVER_ROUTE_M)."""

DEFAULT_BOUNDARY_M = 0.5
"""A slot whose measured start lies within this of a cell boundary is not attributed to a cell."""

STATE_VERSION = 1
_PENDING_SLOTS = 4096
"""Route slots remembered while their packet count has not come (older ones are forgotten)."""


class EstimateError(ValueError):
    """A record the estimator cannot read; the message names the field and what is wrong."""


def away_overhead(scenario: Scenario, world: World) -> tuple[int, ...]:
    """Slots of a charge that are not the swap, by where the UAV left the route (g).

    Flight world: its flight out (the leaving slot included) and back, `out_slots[g] + back_slots[g]`
    (docs/flight-world.md); paper's world: the depleted slot, 1 (z stands for the rest)."""
    if check_world(world) == PAPER:
        return (1,) * scenario.G
    m = model_of(scenario, FLIGHT)
    return tuple(int(x) for x in m.out_slots + m.back_slots)


@dataclass(frozen=True)
class Prior:
    """Beta(alpha[c], beta[c]) per cell, the away time and energy costs believed before any sample."""

    alpha: tuple[float, ...]
    beta: tuple[float, ...]
    swap_slots: float
    energy_cost: tuple[float, ...]
    description: str

    @classmethod
    def from_scenario(cls, scenario: Scenario, weight: float | None = None) -> Prior:
        """The scenario's p, worth `weight` node-slots per cell (default: one slot over it, K_c)."""
        alpha, beta = [], []
        for p, k in zip(scenario.iot.p, scenario.iot.nodes_per_cell, strict=True):
            w = float(k if weight is None else weight)
            if not w > 0:
                raise EstimateError(f"prior weight must be positive, got {w!r}")
            # Keep both parameters positive for a p of exactly 0 or 1.
            alpha.append(max(w * p, 1e-3))
            beta.append(max(w * (1.0 - p), 1e-3))
        what = "one slot per cell" if weight is None else f"{weight:g} node-slots per cell"
        return cls(tuple(alpha), tuple(beta), scenario.z, tuple(map(float, scenario.uav.energy_cost)),
                   f"scenario {scenario.name} ({what})")

    @classmethod
    def uniform(cls, scenario: Scenario) -> Prior:
        """Beta(1, 1) for every cell; away and energy as the scenario says until measured."""
        n = scenario.N
        return cls((1.0,) * n, (1.0,) * n, scenario.z, tuple(map(float, scenario.uav.energy_cost)),
                   "uniform Beta(1, 1)")


@dataclass(frozen=True)
class CellEstimate:
    cell: int
    nodes: int
    slots: int
    packets: int
    mean: float
    low: float
    high: float
    prior_mean: float


@dataclass(frozen=True)
class RunningEstimate:
    samples: int
    mean: float
    """The samples' mean; the prior value while there is none."""
    low: float | None
    high: float | None
    """None below two samples."""


@dataclass(frozen=True)
class Estimates:
    cells: tuple[CellEstimate, ...]
    away_slots: RunningEstimate
    """Slots away per charge, the depleted slot included."""
    swap_slots: RunningEstimate
    """The time away less the world's flight out and back: the swap time z as measured."""
    energy: tuple[RunningEstimate, ...]
    excluded: dict[str, int]
    confidence: float
    prior: str

    @property
    def p(self) -> tuple[float, ...]:
        return tuple(c.mean for c in self.cells)

    @property
    def p_interval(self) -> tuple[tuple[float, float], ...]:
        return tuple((c.low, c.high) for c in self.cells)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["p"] = list(self.p)
        d["p_interval"] = [list(i) for i in self.p_interval]
        return d


@dataclass
class _Sums:
    """Count, sum and sum of squares of integer samples: exact, so online = offline."""

    n: int = 0
    total: int = 0
    squares: int = 0

    def add(self, x: int) -> None:
        self.n += 1
        self.total += x
        self.squares += x * x

    def estimate(self, prior: float, z: float) -> RunningEstimate:
        if self.n == 0:
            return RunningEstimate(0, prior, None, None)
        mean = self.total / self.n
        if self.n < 2:
            return RunningEstimate(1, mean, None, None)
        var = max((self.squares - self.n * mean * mean) / (self.n - 1), 0.0)
        half = z * math.sqrt(var / self.n)
        return RunningEstimate(self.n, mean, mean - half, mean + half)


@dataclass
class _Route:
    slot: int
    cell: int
    energy: int | None
    level: int | None
    off_band: bool
    battery_known: bool
    at_boundary: bool = False


@dataclass
class _State:
    packets: list[int]
    trials: list[int]
    slots: list[int]
    away: _Sums = field(default_factory=_Sums)
    swap: _Sums = field(default_factory=_Sums)
    energy: list[_Sums] = field(default_factory=list)
    excluded: Counter[str] = field(default_factory=Counter)


class FlightEstimator:
    """Feed it slot-log records with `observe`; read `estimates()` at any time (cheap)."""

    def __init__(self, scenario: Scenario, prior: Prior | None = None, *, confidence: float = 0.95,
                 band_m: float | None = None, world: World = FLIGHT, overhead: Sequence[int] | None = None,
                 boundary_m: float = DEFAULT_BOUNDARY_M) -> None:
        if not 0.0 < confidence < 1.0:
            raise EstimateError(f"confidence must be in (0, 1), got {confidence!r}")
        self.scenario = scenario
        self.prior = prior if prior is not None else Prior.from_scenario(scenario)
        if len(self.prior.alpha) != scenario.N or len(self.prior.energy_cost) != scenario.A:
            raise EstimateError(f"prior {self.prior.description!r} does not fit scenario {scenario.name}")
        self.confidence = confidence
        self.band_m = band_m if band_m is not None else getattr(scenario.iot, "radio_range_m", DEFAULT_BAND_M)
        if not (math.isfinite(boundary_m) and boundary_m >= 0.0):
            raise EstimateError(f"boundary_m must be a distance >= 0, got {boundary_m!r}")
        self.boundary_m = boundary_m
        self.world = world
        """The world whose flight out and back the time away is read in (not the swap: `away_overhead`)."""
        # Slots away that are not the swap, by where the UAV left (a tuple: it travels to the worker).
        self.overhead = tuple(overhead) if overhead is not None else away_overhead(scenario, world)
        if len(self.overhead) != scenario.G:
            raise EstimateError(f"overhead has {len(self.overhead)} entries, scenario has G = {scenario.G}")
        n = scenario.N
        self._s = _State([0] * n, [0] * n, [0] * n, energy=[_Sums() for _ in range(scenario.A)])
        self._routes: dict[int, _Route] = {}
        self._last: _Route | None = None
        self._depleted_at: tuple[int, int] | None = None  # slot, global location
        self.records = 0

    # -- feeding -----------------------------------------------------------------------------------
    def new_flight(self) -> None:
        """A new slot log begins: forget the slots in progress, keep what was learned."""
        self._routes.clear()
        self._last = None
        self._depleted_at = None

    def observe(self, record: Mapping[str, Any]) -> None:
        """One slot-log record (a route / depleted / away / no_state slot, or a packets count)."""
        kind = record.get("kind")
        self.records += 1
        if kind == PACKETS_KIND:
            self._packets(record)
        elif kind == "route":
            self._route(record)
        elif kind == "depleted":
            self._last = None  # the reading at depletion is clipped at 0: no energy sample
            self._s.excluded["energy_at_depletion"] += 1
            g = record.get("global_location")
            left = g if isinstance(g, int) and 0 <= g < self.scenario.G else -1
            self._depleted_at = (_int(record, "slot"), left)
        elif kind in ("away", "no_state"):
            self._last = None
        else:
            raise EstimateError(f"record kind {kind!r} is not a slot-log kind")

    def observe_all(self, records: Sequence[Mapping[str, Any]]) -> None:
        for record in records:
            self.observe(record)

    def _route(self, record: Mapping[str, Any]) -> None:
        s = self.scenario
        slot = _int(record, "slot")
        cell = _int(record, "cell")
        if not 0 <= cell < s.N:
            raise EstimateError(f"slot {slot}: cell {cell} outside 0..{s.N - 1}")
        faults = record.get("faults") or ()
        cross = record.get("cross_m")
        off_band = "off_route" in faults or (isinstance(cross, int | float) and cross > self.band_m)
        energy = record.get("energy")
        level = record.get("speed_level")
        here = _Route(slot, cell, energy if isinstance(energy, int) else None,
                      level if isinstance(level, int) and 0 <= level < s.A else None,
                      off_band, "battery_unknown" not in faults,
                      self.at_cell_boundary(cell, record.get("along_m")))
        if self._depleted_at is not None:
            left_slot, left_g = self._depleted_at
            self._s.away.add(slot - left_slot)
            if left_g < 0:
                self._s.excluded["swap_location_unknown"] += 1
            else:
                self._s.swap.add(slot - left_slot - self.overhead[left_g])
            self._depleted_at = None
        last = self._last
        if last is not None and last.slot == slot - 1 and last.level is not None:
            if not (last.battery_known and here.battery_known) or last.energy is None or here.energy is None:
                self._s.excluded["energy_unknown"] += 1
            elif last.off_band:
                self._s.excluded["energy_off_route"] += 1
            elif here.energy > last.energy:
                self._s.excluded["energy_rose"] += 1
            else:
                self._s.energy[last.level].add(last.energy - here.energy)
        self._last = here
        self._routes[slot] = here
        if len(self._routes) > _PENDING_SLOTS:
            del self._routes[min(self._routes)]

    def at_cell_boundary(self, cell: int, along: Any) -> bool:
        """Does the measured along-track position (a record without one: no) put the slot's start in
        another cell than `cell`, or within `boundary_m` of a cell boundary?"""
        if not isinstance(along, int | float) or isinstance(along, bool) or not math.isfinite(along):
            return False
        length = self.scenario.route.cell_length_m
        a = float(along) % (length * self.scenario.N)
        into = a - cell * length
        return not (self.boundary_m <= into < length - self.boundary_m)

    def _packets(self, record: Mapping[str, Any]) -> None:
        slot = _int(record, "slot")
        d = _int(record, "packets")
        other = _int(record, "other_cells")
        complete = record.get("complete")
        if not isinstance(complete, bool):
            raise EstimateError(f"slot {slot}: field 'complete' must be true or false, got {complete!r}")
        route = self._routes.pop(slot, None)
        ex = self._s.excluded
        if route is None:
            ex["packets_without_route_slot"] += 1
        elif not complete:
            ex["packets_incomplete"] += 1
        elif route.at_boundary:
            ex["at_cell_boundary"] += 1
        elif other > 0:
            ex["cell_mismatch"] += 1
        elif route.off_band:
            ex["off_band"] += 1
        elif not 0 <= d <= self.scenario.iot.nodes_per_cell[route.cell]:
            ex["packets_out_of_range"] += 1
        else:
            c = route.cell
            self._s.packets[c] += d
            self._s.trials[c] += self.scenario.iot.nodes_per_cell[c]
            self._s.slots[c] += 1

    # -- reading -----------------------------------------------------------------------------------
    def estimates(self) -> Estimates:
        pr, s = self.prior, self._s
        tail = (1.0 - self.confidence) / 2.0
        cells = []
        for c in range(self.scenario.N):
            a = pr.alpha[c] + s.packets[c]
            b = pr.beta[c] + (s.trials[c] - s.packets[c])
            cells.append(CellEstimate(c, self.scenario.iot.nodes_per_cell[c], s.slots[c], s.packets[c],
                                      a / (a + b), beta_quantile(tail, a, b), beta_quantile(1.0 - tail, a, b),
                                      pr.alpha[c] / (pr.alpha[c] + pr.beta[c])))
        z = NormalDist().inv_cdf(1.0 - tail)
        return Estimates(
            cells=tuple(cells),
            away_slots=s.away.estimate(pr.swap_slots + 1.0, z),  # until measured: the paper's 1 + z
            swap_slots=s.swap.estimate(pr.swap_slots, z),
            energy=tuple(e.estimate(pr.energy_cost[a], z) for a, e in enumerate(s.energy)),
            excluded=dict(sorted(s.excluded.items())),
            confidence=self.confidence,
            prior=pr.description,
        )

    def posterior(self) -> tuple[tuple[float, float], ...]:
        """Beta(α, β) per cell (for posterior sampling)."""
        pr, s = self.prior, self._s
        return tuple((pr.alpha[c] + s.packets[c], pr.beta[c] + s.trials[c] - s.packets[c])
                     for c in range(self.scenario.N))

    # -- persistence -------------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """The sufficient statistics as plain JSON data (what the companion's store keeps)."""
        s = self._s
        return {"version": STATE_VERSION, "scenario": self.scenario.name, "cells": self.scenario.N,
                "levels": self.scenario.A, "packets": list(s.packets), "trials": list(s.trials),
                "slots": list(s.slots), "away": asdict(s.away), "swap": asdict(s.swap),
                "energy": [asdict(e) for e in s.energy],
                "excluded": dict(s.excluded), "records": self.records}

    def snapshot(self) -> FlightEstimator:
        """A copy of what was learned (not the slots in progress), for a worker thread to plan from."""
        copy = FlightEstimator(self.scenario, self.prior, confidence=self.confidence, band_m=self.band_m,
                               world=self.world, overhead=self.overhead, boundary_m=self.boundary_m)
        copy.restore(self.state())
        return copy

    def restore(self, state: Mapping[str, Any]) -> None:
        """Go on from a saved `state()` (same scenario shape); refuses one that does not fit."""
        if state.get("version") != STATE_VERSION or state.get("cells") != self.scenario.N \
                or state.get("levels") != self.scenario.A:
            raise EstimateError(f"saved estimates do not fit scenario {self.scenario.name} "
                                f"(cells {state.get('cells')}, levels {state.get('levels')})")
        try:
            self._s = _State([int(x) for x in state["packets"]], [int(x) for x in state["trials"]],
                             [int(x) for x in state["slots"]], _Sums(**state["away"]), _Sums(**state["swap"]),
                             [_Sums(**e) for e in state["energy"]], Counter(state["excluded"]))
            self.records = int(state["records"])
        except (KeyError, TypeError, ValueError) as exc:
            raise EstimateError(f"saved estimates are malformed ({exc})") from None


def _int(record: Mapping[str, Any], key: str) -> int:
    value = record.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise EstimateError(f"field {key!r} must be an integer, got {value!r}")
    return value
