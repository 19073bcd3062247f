"""How big a world the project takes: every scenario is checked against these before anything is built.

A scenario file is input from outside; one with `battery_units = 10**12` or `location_step_m = 1e-300`
would otherwise ask the solver for terabytes, and one with 10**9 nodes would stall the mock's draws.
The limits are generous for the paper's kind of world (`paper`: 5 808 states, 64 nodes) and each
error says which limit a file passed.
"""

from __future__ import annotations

MAX_SCENARIO_BYTES = 1 << 20
"""A scenario file is a few hundred bytes; a megabyte is refused before it is parsed."""
MAX_STATES = 2_000_000
"""G·(E+1) + G: the exact solver holds a few arrays of this length (tens of MB at the limit)."""
MAX_CELLS = 10_000
MAX_SPEED_LEVELS = 64
MAX_NODES_PER_CELL = 100_000
MAX_NODES = 1_000_000
"""Nodes summed over the cells: the mock draws each one every slot."""
MAX_ADVANCE = 10_000
"""Locations advanced in one slot at any speed level."""
MAX_ENERGY_COST = 1_000_000
MAX_SLOT_S = 3_600.0
MAX_SPEED_MPS = 1_000.0
MAX_DISTANCE_M = 1.0e7
"""Lengths and coordinates (the Earth's circumference is 4·10^7 m)."""
MAX_ALTITUDE_M = 10_000.0
MAX_MEAN_SLOTS = 1.0e6
MAX_MAGNITUDE = 1.0e12
"""Reward weights."""
