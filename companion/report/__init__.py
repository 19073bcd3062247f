"""What a flight tells: the MQTT reporter, the flight's summary.

`companion.report.plot` (matplotlib) is imported on its own."""

from companion.report.reporter import Reporter
from companion.report.summary import FlightSummary, summarize, table

__all__ = [
    "FlightSummary", "Reporter", "summarize", "table",
]
