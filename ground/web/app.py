"""The dashboard and the JSON API, on Starlette (served by uvicorn in `ground serve`).

- `GET /`: the dashboard (static page; it draws what `/api/live` streams);
- `GET /api/live`: server-sent events, one JSON snapshot of the fleet per change (at most 10 a second);
- `GET /api/fleet`: the same snapshot, once;
- `GET /api/summary`: `{"uavs": {ID: {"packets", "slots", "charges", "status", "realized_gain", ...}},
  "packets_total"}`, counted from the database (so it holds what every ground process stored);
- `GET /api/packets?uav=&since=&limit=`: packets with an id above `since`, oldest first, and `next`,
  the cursor of the following page (null at the end).
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from ground.db.database import Database
from ground.fleet import Fleet
from ground.messages import TOPIC_PATTERN
from ground.plan import Plan
from ground.web.live import LiveFeed

STATIC = Path(__file__).resolve().parent / "static"
MAX_PAGE = 1000
SUMMARY_CACHE_S = 0.5


class BadRequestError(ValueError):
    pass


def make_app(live: LiveFeed, db: Database, default_plan: Plan) -> Starlette:
    """The ASGI app, reading through `db` (a connection of its own: the ingest writes through another)."""
    state: dict[str, Any] = {"summary": None, "summary_at": 0.0}
    lock = asyncio.Lock()

    async def index(request: Request) -> Response:
        return FileResponse(STATIC / "index.html")

    async def fleet(request: Request) -> Response:
        return JSONResponse(live.snapshot())

    async def stream(request: Request) -> Response:
        return StreamingResponse(live.stream(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})

    async def summary(request: Request) -> Response:
        async with lock:
            if state["summary"] is None or time.monotonic() - state["summary_at"] > SUMMARY_CACHE_S:
                loaded = await asyncio.to_thread(Fleet.load, db, default_plan)
                state["summary"], state["summary_at"] = loaded.summary(), time.monotonic()
        return JSONResponse(state["summary"])

    async def packets(request: Request) -> Response:
        try:
            uav = request.query_params.get("uav") or None
            if uav is not None and TOPIC_PATTERN.fullmatch(f"fastorslow/uav/{uav}/data") is None:
                raise BadRequestError(f"uav {uav!r} is not a UAV id")
            since = _int_param(request, "since", 0, 0, 2**62)
            limit = _int_param(request, "limit", 100, 1, MAX_PAGE)
        except BadRequestError as error:
            return JSONResponse({"error": str(error)}, status_code=400)
        rows = await asyncio.to_thread(db.packets, uav=uav, since=since, limit=limit)
        return JSONResponse({"packets": rows, "next": rows[-1]["id"] if len(rows) == limit else None})

    return Starlette(routes=[
        Route("/", index),
        Route("/api/live", stream),
        Route("/api/fleet", fleet),
        Route("/api/summary", summary),
        Route("/api/packets", packets),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ])


def _int_param(request: Request, name: str, default: int, low: int, high: int) -> int:
    text = request.query_params.get(name)
    if text is None or text == "":
        return default
    try:
        value = int(text)
    except ValueError:
        raise BadRequestError(f"{name}={text!r} is not an integer") from None
    if not low <= value <= high:
        raise BadRequestError(f"{name}={value} is not in [{low}, {high}]")
    return value
