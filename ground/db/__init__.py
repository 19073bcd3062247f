"""The ground's database: SQLite (embedded) or PostgreSQL, one schema, migrated by the tool."""

from ground.db.database import Database, DatabaseError, Stored, open_database
from ground.db.schema import MIGRATIONS, SCHEMA_VERSION, Migration
from ground.db.url import DatabaseUrl, DatabaseUrlError

__all__ = ["MIGRATIONS", "SCHEMA_VERSION", "Database", "DatabaseError", "DatabaseUrl", "DatabaseUrlError",
           "Migration", "Stored", "open_database"]
