"""The dashboard and the JSON API (Starlette), and the live feed that pushes snapshots to pages."""

from ground.web.app import make_app
from ground.web.live import LiveFeed

__all__ = ["LiveFeed", "make_app"]
