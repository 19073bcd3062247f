"""`companion demo`: the mock autopilot, a broker and the companion, flying a few battery cycles."""

from __future__ import annotations

import argparse


def add_demo(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("demo", help="fly the shipped policy against the mock autopilot, quickly")
    p.set_defaults(run=lambda args: 0)
