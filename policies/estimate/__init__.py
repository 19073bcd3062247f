"""Estimating the world from what a flight records: p per cell, the time away, the energy per level."""

from policies.estimate.calibrated import calibrated, read_slot_log, to_toml
from policies.estimate.estimator import (
    PACKETS_KIND,
    CellEstimate,
    EstimateError,
    Estimates,
    FlightEstimator,
    Prior,
    RunningEstimate,
    away_overhead,
)

__all__ = [
    "PACKETS_KIND",
    "CellEstimate",
    "EstimateError",
    "Estimates",
    "FlightEstimator",
    "Prior",
    "RunningEstimate",
    "away_overhead",
    "calibrated",
    "read_slot_log",
    "to_toml",
]
