"""The `--adapt` options `companion fly` and `companion demo` share, and their checks."""

from __future__ import annotations

import argparse

from companion.adapt.learning import AdaptConfig
from policies.adapt import DEFAULT_RULE, RULES


class AdaptOptionError(ValueError):
    """An `--adapt` option that cannot be used; the message names it."""


def add_adapt_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("adaptive flight (docs/adaptive.md)")
    g.add_argument("--adapt", action="store_true",
                   help="learn p, the time away and the energy per level in flight and re-plan exactly")
    g.add_argument("--rule", choices=RULES, default=DEFAULT_RULE,
                   help=f"exploration rule of the re-plans (default {DEFAULT_RULE}; bench/exploration.py)")
    g.add_argument("--prior", choices=("scenario", "uniform"), default="scenario",
                   help="p's prior: the scenario's p (default) or Beta(1, 1) for every cell")
    g.add_argument("--prior-weight", type=float, metavar="W",
                   help="node-slots the scenario's p is worth per cell (default K_c: one slot)")
    g.add_argument("--learn-energy", action="store_true",
                   help="re-plan with the measured energy per level too (default: the scenario's m_a)")
    g.add_argument("--replan-every", type=int, metavar="SLOTS",
                   help="also re-plan every SLOTS route slots (default: at each charge only)")


def adapt_config(args: argparse.Namespace, seed: int = 0) -> AdaptConfig | None:
    """The learner's settings, or None without `--adapt`; raises `AdaptOptionError` on a bad option."""
    defaults = (("--prior", "scenario"), ("--prior-weight", None), ("--learn-energy", False),
                ("--replan-every", None), ("--rule", DEFAULT_RULE))
    used = [name for name, default in defaults
            if getattr(args, name[2:].replace("-", "_")) != default]
    if not args.adapt:
        if used:
            raise AdaptOptionError(f"{used[0]} applies to --adapt only")
        return None
    if args.prior_weight is not None and (args.prior == "uniform" or not args.prior_weight > 0):
        raise AdaptOptionError("--prior-weight: expected a positive number, with --prior scenario")
    if args.replan_every is not None and args.replan_every < 1:
        raise AdaptOptionError(f"--replan-every: expected a positive slot count, got {args.replan_every}")
    return AdaptConfig(rule=args.rule, uniform_prior=args.prior == "uniform", prior_weight=args.prior_weight,
                       replan_every_slots=args.replan_every, seed=seed, learn_energy=args.learn_energy)
