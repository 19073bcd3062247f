"""A mock PX4 autopilot over MAVLink 2, with the scenario's battery, charging station and IoT nodes.

Run it with `sitl-mock` (sitl_mock.cli); docs/sitl_mock.md states its behaviour and log schema.
"""

from sitl_mock.autopilot import Autopilot, MockConfig

__all__ = ["Autopilot", "MockConfig"]
