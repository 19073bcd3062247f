"""The ground station: every UAV's packets, statuses, slots and events in one database, shown live.

It meets the companions only over MQTT (`fastorslow/uav/<uav_id>/{data,status,slot,event}`); it
never imports the companion or the mock. docs/ground.md describes the topics, schema and API.
"""

from ground.broker import BrokerAddress, BrokerUrlError
from ground.db.database import Database, DatabaseError, Stored, open_database
from ground.db.url import DatabaseUrl, DatabaseUrlError
from ground.fleet import Fleet, UavView
from ground.ingest import Ingest
from ground.messages import Event, Packet, Quarantined, SlotReport, Status, parse
from ground.plan import Plan

__all__ = [
    "BrokerAddress",
    "BrokerUrlError",
    "Database",
    "DatabaseError",
    "DatabaseUrl",
    "DatabaseUrlError",
    "Event",
    "Fleet",
    "Ingest",
    "Packet",
    "Plan",
    "Quarantined",
    "SlotReport",
    "Status",
    "Stored",
    "UavView",
    "open_database",
    "parse",
]
