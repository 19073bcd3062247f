"""A picture of a flight: the route coloured by speed, energy against time, the charges marked.

It reads either record of a flight, or both: the mock's ground-truth log (JSON lines of kind
"slot" with the world time `t`, `north`, `east`, `speed_mps`, `energy_units`, `over_route`, and of
kind "event", `battery_swapped` among them; docs/sitl_mock.md) and the companion's own slot log
(JSON lines of `companion.flight.mission.SlotRecord`: `slot`, `autopilot_time_s`, `kind` route / depleted /
away, `along_m`, `energy`, `speed_level`). The truth log has the positions the vehicle really flew;
the companion's log has where it believed it was, placed on the route by its along-track position.

    python -m companion.report.plot --scenario tiny --truth truth.jsonl [--slots slots.jsonl] --out flight.png
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from policies.estimate import PACKETS_KIND
from policies.world.route import RouteGeometry
from policies.world.scenario import Scenario, load


class FlightLogError(ValueError):
    """A flight record that cannot be read; the message names the file, the line and what is wrong."""


@dataclass(frozen=True)
class TrackPoint:
    """Where the UAV was at time t (s), how fast it flew, its energy (units), whether on the route."""

    t: float
    north: float
    east: float
    speed_mps: float
    energy: float | None
    on_route: bool


@dataclass(frozen=True)
class FlightTrack:
    """One record of a flight, read into the same shape whichever side wrote it."""

    source: str
    points: tuple[TrackPoint, ...]
    charges: tuple[float, ...]
    """Times at which a charge ended (the battery swapped, or the companion back on the route)."""
    away: tuple[tuple[float, float], ...]
    """Intervals (start, end) spent off the route for a charge, transit included."""
    energy: tuple[tuple[float, float | None], ...]
    """(t, energy units) for every slot of the record; None where the record has no energy."""


def _lines(path: Path) -> Iterator[tuple[int, dict[str, Any]]]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise FlightLogError(f"{path}: cannot read ({error.strerror})") from None
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as error:
            raise FlightLogError(f"{path}:{number}: not JSON ({error.msg})") from None
        if not isinstance(record, dict):
            raise FlightLogError(f"{path}:{number}: expected a JSON object, got {type(record).__name__}")
        yield number, record


def _number(path: Path, number: int, record: dict[str, Any], key: str) -> float:
    value = record.get(key)
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise FlightLogError(f"{path}:{number}: field {key!r} must be a number, got {value!r}")
    return float(value)


def _optional_number(record: dict[str, Any], key: str) -> float | None:
    value = record.get(key)
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def _intervals(flags: Sequence[tuple[float, bool]]) -> tuple[tuple[float, float], ...]:
    """Maximal runs of `True` in a time series of (t, flag), as (first t, first t after the run)."""
    runs: list[tuple[float, float]] = []
    start: float | None = None
    for t, flag in flags:
        if flag and start is None:
            start = t
        elif not flag and start is not None:
            runs.append((start, t))
            start = None
    if start is not None:
        runs.append((start, flags[-1][0]))
    return tuple(runs)


def read_truth_log(path: Path) -> FlightTrack:
    """The mock's ground truth: every slot's true position, speed and energy, and the battery swaps."""
    points: list[TrackPoint] = []
    swaps: list[float] = []
    for number, record in _lines(path):
        if record.get("kind") == "slot":
            points.append(TrackPoint(
                t=_number(path, number, record, "t"),
                north=_number(path, number, record, "north"),
                east=_number(path, number, record, "east"),
                speed_mps=_optional_number(record, "speed_mps") or 0.0,
                energy=_optional_number(record, "energy_units"),
                on_route=bool(record.get("over_route")),
            ))
        elif record.get("kind") == "event" and record.get("event") == "battery_swapped":
            swaps.append(_number(path, number, record, "t"))
    if not points:
        raise FlightLogError(f"{path}: no slot records (kind 'slot'); is it the mock's --log file?")
    # Away for a charge: off the route between leaving it and coming back, around a battery swap.
    flown = [p for p in points if p.on_route]
    first_on = flown[0].t if flown else points[-1].t
    away = [(start, end) for start, end in _intervals([(p.t, not p.on_route) for p in points])
            if start >= first_on and any(start <= swap <= end for swap in swaps)]
    energy = tuple((p.t, p.energy) for p in points)
    return FlightTrack(f"ground truth ({path.name})", tuple(points), tuple(swaps), tuple(away), energy)


def read_slot_log(path: Path, scenario: Scenario) -> FlightTrack:
    """The companion's own record: positions on the route from `along_m`, speed from `speed_level`."""
    route = RouteGeometry.of(scenario)
    speeds = scenario.uav.speeds_mps
    points: list[TrackPoint] = []
    kinds: list[tuple[float, bool]] = []
    energy: list[tuple[float, float | None]] = []
    for number, record in _lines(path):
        kind = record.get("kind")
        if kind == PACKETS_KIND:
            continue  # a slot's packet count, written later by --adapt (docs/adaptive.md): not a slot
        t = _number(path, number, record, "autopilot_time_s")
        kinds.append((t, kind in ("depleted", "away")))
        energy.append((t, _optional_number(record, "energy") if kind in ("route", "depleted") else None))
        along = _optional_number(record, "along_m")
        level = record.get("speed_level")
        if kind != "route" or along is None or not isinstance(level, int) or not 0 <= level < len(speeds):
            continue
        north, east = route.point_at(along)
        units = _optional_number(record, "energy")
        points.append(TrackPoint(t, north, east, float(speeds[level]), units, on_route=True))
    if not kinds:
        raise FlightLogError(f"{path}: no slot records; is it the companion's slot log?")
    away = _intervals(kinds)
    charges = tuple(end for _, end in away)
    return FlightTrack(f"companion ({path.name})", tuple(points), charges, away, tuple(energy))


def _draw_route(axes: Axes, scenario: Scenario, track: FlightTrack, away: Sequence[tuple[float, float]],
                speed_norm: Normalize) -> LineCollection:
    corners = list(scenario.flight.route_ned)
    axes.plot([c[1] for c in [*corners, corners[0]]], [c[0] for c in [*corners, corners[0]]],
              color="0.8", linewidth=6, solid_capstyle="round", zorder=1, label="route")
    station = scenario.flight.station_ned
    axes.plot([station[1]], [station[0]], marker="s", markersize=10, color="tab:green", linestyle="",
              zorder=4, label="charging station")
    pairs = zip(track.points, track.points[1:], strict=False)
    segments = [[(a.east, a.north), (b.east, b.north)] for a, b in pairs]
    speeds = [b.speed_mps for b in track.points[1:]]
    lines = LineCollection(segments, cmap="viridis", norm=speed_norm, linewidths=2.2, zorder=3)
    lines.set_array(speeds)
    axes.add_collection(lines)
    # Where each charge began: where the UAV was when it left the route for the station.
    departures = [max((p for p in track.points if p.t <= start), key=lambda p: p.t, default=None)
                  for start, _ in away]
    marks = [p for p in departures if p is not None]
    if marks:
        axes.plot([p.east for p in marks], [p.north for p in marks], marker="x", markersize=10,
                  markeredgewidth=2.5, color="tab:red", linestyle="", zorder=5, label="left to charge")
    axes.set_aspect("equal", adjustable="datalim")
    axes.autoscale_view()
    axes.set_xlabel("east (m)")
    axes.set_ylabel("north (m)")
    axes.set_title(f"route coloured by speed: {track.source}")
    axes.legend(loc="upper right", fontsize="small")
    return lines


def _draw_energy(axes: Axes, scenario: Scenario, tracks: Sequence[FlightTrack]) -> None:
    styles = ["-", "--"]
    for style, track in zip(styles, tracks, strict=False):
        # NaN where the record has no energy (away, charging): the line breaks instead of lying.
        axes.plot([t for t, _ in track.energy], [math.nan if e is None else e for _, e in track.energy],
                  style, linewidth=1.6, label=f"energy, {track.source}")
    # The charges as the truth has them (battery swaps), the time away as the companion lived it
    # (its record says when it left the route and when it was back); each from the other if alone.
    charged = tracks[0]
    away = tracks[-1]
    for index, (start, end) in enumerate(away.away):
        axes.axvspan(start, end, color="tab:orange", alpha=0.2,
                     label="away to charge" if index == 0 else None)
    for index, t in enumerate(charged.charges):
        axes.axvline(t, color="tab:red", linewidth=1.0,
                     label=("battery swapped" if charged is not away or len(tracks) > 1 else "charged")
                     if index == 0 else None)
    axes.axhline(scenario.E, color="0.6", linewidth=0.8, linestyle=":")
    axes.set_ylim(bottom=0, top=scenario.E * 1.08)
    axes.set_xlabel("time (s, autopilot clock)")
    axes.set_ylabel("energy (units)")
    axes.set_title(f"energy against time: {len(charged.charges)} charge(s)")
    axes.legend(loc="lower left", fontsize="small")


def plot_flight(scenario: Scenario, tracks: Sequence[FlightTrack], out: Path, *,
                title: str | None = None) -> Path:
    """Write the PNG: the first track's route coloured by speed, every track's energy against time."""
    if not tracks:
        raise ValueError("plot_flight: no flight record given (a truth log, a slot log, or both)")
    main = tracks[0]
    speeds = [p.speed_mps for p in main.points if math.isfinite(p.speed_mps)]
    top = max([*scenario.uav.speeds_mps, *speeds]) if speeds else max(scenario.uav.speeds_mps)
    norm = Normalize(vmin=0.0, vmax=top)
    figure = Figure(figsize=(13, 5.5), layout="constrained")
    route_axes, energy_axes = figure.subplots(1, 2, width_ratios=[1, 1.4])
    lines = _draw_route(route_axes, scenario, main, tracks[-1].away, norm)
    figure.colorbar(lines, ax=route_axes, label="speed (m/s)", shrink=0.85)
    _draw_energy(energy_axes, scenario, tracks)
    figure.suptitle(title or f"flight over scenario {scenario.name!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=110)  # a bare Figure draws with the Agg canvas: no display, no pyplot state
    return out


def plot_from_logs(scenario: Scenario, out: Path, *, truth: Path | None = None, slots: Path | None = None,
                   title: str | None = None) -> Path:
    """Read whichever records exist (truth first: it has the real positions) and plot them."""
    tracks = []
    if truth is not None:
        tracks.append(read_truth_log(truth))
    if slots is not None:
        tracks.append(read_slot_log(slots, scenario))
    return plot_flight(scenario, tracks, out, title=title)


def write_flight_plot(scenario: Scenario, truth_log: Path | None, slot_log: Path | None, out: Path) -> Path:
    """The demo's call: both records of one flight into one PNG (either may be None)."""
    return plot_from_logs(scenario, out, truth=truth_log, slots=slot_log)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m companion.report.plot",
                                     description="Plot a flight from its records (a PNG).")
    parser.add_argument("--scenario", required=True, help="scenario name or TOML path")
    parser.add_argument("--truth", type=Path, help="the mock's ground-truth log (--log of sitl-mock)")
    parser.add_argument("--slots", type=Path, help="the companion's slot log")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    args = parser.parse_args(argv)
    if args.truth is None and args.slots is None:
        parser.error("give --truth, --slots or both")
    try:
        written = plot_from_logs(load(args.scenario), args.out, truth=args.truth, slots=args.slots)
    except FlightLogError as error:
        parser.exit(2, f"error: {error}\n")
    print(written)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
