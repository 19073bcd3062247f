"""`policies train ALGORITHM ...`: one module per learner, each exposing `register(subparsers)`."""

from __future__ import annotations

import importlib

from policies.commands import Subparsers

TRAINERS = ("policies.commands.train_qlearning", "policies.commands.train_d3ql")
"""Modules whose `register(subparsers)` adds `policies train <algorithm>`."""


def register(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("train", help="train a learner on the simulator", description=__doc__)
    algorithms = p.add_subparsers(dest="algorithm", required=True, metavar="ALGORITHM")
    for name in TRAINERS:
        importlib.import_module(name).register(algorithms)
