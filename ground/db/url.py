"""Where the ground's database is: `sqlite:///FILE` (embedded, the default) or `postgresql://…`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

DEFAULT_SQLITE = "sqlite:///ground.sqlite"


class DatabaseUrlError(ValueError):
    """A database URL the ground cannot use; the message names the URL and what is wrong."""


@dataclass(frozen=True)
class DatabaseUrl:
    dialect: str
    """"sqlite" or "postgresql"."""
    url: str
    path: Path | None = None
    """The file, for SQLite."""

    @classmethod
    def parse(cls, url: str) -> DatabaseUrl:
        parts = urlsplit(url)
        if parts.scheme == "sqlite":
            # sqlite:///relative/file and sqlite:////absolute/file, as SQLAlchemy spells them.
            if parts.netloc or not parts.path.startswith("/") or len(parts.path) < 2:
                raise DatabaseUrlError(f"database URL {url!r}: SQLite is sqlite:///FILE (three slashes)")
            return cls("sqlite", url, Path(parts.path[1:]))
        if parts.scheme in ("postgresql", "postgres"):
            if parts.query and "host=" not in parts.query and not parts.hostname:
                raise DatabaseUrlError(f"database URL {url!r}: no host")
            if not (parts.hostname or "host=" in parts.query):
                raise DatabaseUrlError(f"database URL {url!r}: no host (postgresql://USER@HOST:PORT/DB)")
            try:
                parts.port  # noqa: B018  (raises ValueError on a port that is not a number)
            except ValueError as error:
                raise DatabaseUrlError(f"database URL {url!r}: {error}") from None
            return cls("postgresql", url)
        raise DatabaseUrlError(f"database URL {url!r}: scheme {parts.scheme!r} is neither sqlite "
                               "nor postgresql")

    @property
    def redacted(self) -> str:
        """The URL without its password, for logs."""
        parts = urlsplit(self.url)
        if parts.password is None:
            return self.url
        return self.url.replace(f":{parts.password}@", ":***@", 1)
