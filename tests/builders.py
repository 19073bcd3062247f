"""Keyword builders for test data: say only what the test is about, the rest is an ordinary value."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from companion.flight.record import SlotRecord
from companion.vehicle.interface import FlightMode, Telemetry
from policies.world.scenario import Scenario

HOVERING = Telemetry(
    autopilot_time_s=0.0, north_m=0.0, east_m=0.0, down_m=-10.0,
    velocity_north_mps=0.0, velocity_east_mps=0.0, velocity_down_mps=0.0,
    battery_fraction=1.0, battery_resolution=1e-4,
    flight_mode=FlightMode.OFFBOARD, armed=True, in_air=True, received_wall_s=100.0,
)
"""A full vehicle hovering 10 m above the origin in OFFBOARD, stamped at autopilot time 0."""


def telemetry(**fields: Any) -> Telemetry:
    """`HOVERING` with the fields given, e.g. `telemetry(north_m=2.5, battery_fraction=None)`."""
    return replace(HOVERING, **fields)


def route_slot(scenario: Scenario, slot: int, g: int, energy: int, level: int, **fields: Any) -> SlotRecord:
    """A slot decided on the route at global location g (cell and location follow from g)."""
    return SlotRecord(slot, float(slot), "route", global_location=g, cell=scenario.cell_of(g),
                      location=g % scenario.L, energy=energy, speed_level=level, **fields)


def depleted_slot(scenario: Scenario, slot: int, g: int) -> SlotRecord:
    """The slot at energy 0 at global location g: the flight leaves to charge."""
    return SlotRecord(slot, float(slot), "depleted", global_location=g, cell=scenario.cell_of(g),
                      location=g % scenario.L, energy=0)


def away_slot(slot: int) -> SlotRecord:
    return SlotRecord(slot, float(slot), "away")


def no_state_slot(slot: int) -> SlotRecord:
    return SlotRecord(slot, float(slot), "no_state")


def adaptive_tiny() -> Scenario:
    """`tiny` with room for its speeds to matter in the flight world (24 units, ω = 1, p = (0.02,
    0.9)): there the optimum flies the sparse cell fast, and the optimum believed with the cells'
    rates rotated (`policies.adapt.rotated_rates`) earns 55% of it, so that learning p pays; any belief
    within 0.06 of the sparse cell's p and 0.1 of the dense one's gives the optimum. (Tiny itself flies
    level 0 everywhere whatever p is: nothing for a re-plan to change.)"""
    from policies.world.scenario import from_dict, load

    d = load("tiny").to_dict()
    d["name"] = "tiny-adapt"
    d["uav"]["battery_units"] = 24
    d["reward"]["omega"] = 1.0
    d["iot"]["p"] = [0.02, 0.9]
    return from_dict(d, source="tiny-adapt")
