"""`policies calibrate SLOT_LOG... --scenario PRIOR [--world W] --out CALIBRATED.toml`: the world a
flight measured.

Feeds the slot logs, in the order given, to the estimator the companion runs in flight
(`policies.estimate`), prints p per cell, the time away and the energy per level with their
intervals, and writes the calibrated scenario (an ordinary scenario file). `--world` says which
world's flight out and back the time away is read against (flight, as `companion --adapt` flies
and re-plans, by default; paper: z stands for all of it but the depleted slot): the swap time, and
so the calibrated `charging.mean_slots`, is that world's z.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from policies.commands import (
    SCENARIO_HELP,
    CommandError,
    Subparsers,
    add_world_argument,
    emit,
    load_scenario,
)
from policies.estimate import (
    EstimateError,
    Estimates,
    FlightEstimator,
    Prior,
    calibrated,
    read_slot_log,
    to_toml,
)
from policies.estimate.estimator import DEFAULT_BAND_M


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("calibrate", help="estimate p, time away and energy from slot logs",
                              description=__doc__)
    p.add_argument("slot_logs", nargs="+", type=Path, metavar="SLOT_LOG",
                   help="companion slot logs (JSON lines)")
    p.add_argument("--scenario", required=True, metavar="PRIOR", help=f"the prior: {SCENARIO_HELP}")
    p.add_argument("--out", type=Path, metavar="CALIBRATED.toml", help="write the calibrated scenario here")
    p.add_argument("--prior", choices=("scenario", "uniform"), default="scenario",
                   help="p's prior: the scenario's p (default) or Beta(1, 1)")
    p.add_argument("--prior-weight", type=float, metavar="W",
                   help="node-slots the scenario's p is worth per cell (default: K_c, one slot)")
    p.add_argument("--band-m", type=float, default=DEFAULT_BAND_M,
                   help=f"cross-track metres within which nodes are heard (default {DEFAULT_BAND_M:g})")
    add_world_argument(p)
    p.add_argument("--learn-energy", action="store_true",
                   help="write the measured energy per level (rounded) into the calibrated scenario")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=run)


def make_prior(args: argparse.Namespace, scenario: Any) -> Prior:
    if args.prior == "uniform":
        if args.prior_weight is not None:
            raise CommandError("--prior-weight applies to --prior scenario only")
        return Prior.uniform(scenario)
    if args.prior_weight is not None and not args.prior_weight > 0:
        raise CommandError(f"--prior-weight: expected a positive number, got {args.prior_weight}")
    return Prior.from_scenario(scenario, args.prior_weight)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    estimator = FlightEstimator(scenario, make_prior(args, scenario), band_m=args.band_m, world=args.world)
    for path in args.slot_logs:
        if not path.is_file():
            raise CommandError(f"{path}: no such slot log")
    if args.out is not None and not args.out.parent.is_dir():
        raise CommandError(f"--out {args.out}: directory {args.out.parent} does not exist")
    for path in args.slot_logs:
        estimator.new_flight()
        where = str(path)
        try:
            for number, record in read_slot_log(path):
                where = f"{path}:{number}"
                estimator.observe(record)
        except EstimateError as exc:
            message = str(exc)
            raise CommandError(message if message.startswith(str(path)) else f"{where}: {message}") from None
    estimates = estimator.estimates()
    result = {"world": args.world, **summary(estimates)}
    if args.out is not None:
        world = calibrated(scenario, estimates, learn_energy=args.learn_energy)
        logs = " ".join(str(p) for p in args.slot_logs)
        args.out.write_text(to_toml(world, f"Calibrated by `policies calibrate` from {logs}\n"
                                           f"prior: {scenario.source}, {estimates.prior}; "
                                           f"swap time read in the {args.world} world"), encoding="utf-8")
        result["calibrated"] = str(args.out)
    if args.json:
        emit({"estimates": estimates.to_dict(), **result}, True)
    else:
        print(f"world: {args.world} (the swap time is the time away less its flight out and back)")
        print(text(estimates))
        if args.out is not None:
            print(f"calibrated scenario: {args.out}")
    return 0


def summary(estimates: Estimates) -> dict[str, Any]:
    return {"p_estimate": list(estimates.p), "p_interval": [list(i) for i in estimates.p_interval],
            "away_slots": estimates.away_slots.mean, "swap_slots": estimates.swap_slots.mean,
            "energy_per_slot": [e.mean for e in estimates.energy],
            "excluded": estimates.excluded}


def text(estimates: Estimates) -> str:
    """The estimates with their intervals, one line each."""
    pct = f"{estimates.confidence:.0%}"
    lines = [f"prior: {estimates.prior}; intervals: {pct}"]
    for c in estimates.cells:
        lines.append(f"cell {c.cell}: p = {c.mean:.4f}  [{c.low:.4f}, {c.high:.4f}]  "
                     f"({c.slots} slots x {c.nodes} nodes, {c.packets} packets; prior {c.prior_mean:.4f})")
    lines.append("away per charge: " + _running(estimates.away_slots, "slots", "charges"))
    lines.append("swap time (z): " + _running(estimates.swap_slots, "slots", "charges"))
    for a, e in enumerate(estimates.energy):
        lines.append(f"energy at level {a}: " + _running(e, "units/slot", "slots"))
    if estimates.excluded:
        lines.append("excluded: " + ", ".join(f"{k} {v}" for k, v in estimates.excluded.items()))
    return "\n".join(lines)


def _running(e: Any, unit: str, what: str) -> str:
    if e.samples == 0:
        return f"{e.mean:.3f} {unit} (prior; no {what} yet)"
    interval = f"[{e.low:.3f}, {e.high:.3f}]" if e.low is not None else "[no interval: 1 sample]"
    return f"{e.mean:.3f} {unit}  {interval}  ({e.samples} {what})"
