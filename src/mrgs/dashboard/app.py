"""The dashboard web app (Starlette): the page, a JSON snapshot, PNG maps and a live WebSocket.

Routes:

- ``GET /``: the page (plain HTML/JS/CSS from ``mrgs/dashboard/static``).
- ``GET /api/state[?since=REV&wait=S]``: :meth:`DashboardState.snapshot` as JSON; with
  ``since``, answered once the state's revision differs from ``REV`` (or after ``S``
  seconds, at most 30), for scripts that follow a mission.
- ``GET /api/map/{kind}/{robot}.png``: one view as a whole PNG.
- ``WS /ws``: live updates. The server sends text frames ``{"type": "state", ...}``
  (the snapshot) and ``{"type": "map", ...}`` (a map header), each map header followed
  by ``tiles`` binary frames (:func:`mrgs.dashboard.tiles.pack_tile`). The client sends
  ``{"type": "view", "kind": "complete" | "local", "robot": R}`` to choose a map.

Updates are pushed when the state changes, at most ``max_rate`` times per second per
client; a slow client gets fewer, newer updates (the latest state always wins).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from importlib import resources
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from mrgs.dashboard.feed import ClientMaps, MapFeed
from mrgs.dashboard.state import DashboardState, ViewKey
from mrgs.dashboard.tiles import encode_png, grid_image, pack_tile
from mrgs.errors import ConfigError

__all__ = ["STATIC_DIR", "create_app"]

log = logging.getLogger(__name__)

STATIC_DIR = resources.files("mrgs.dashboard") / "static"


def _parse_view(msg: Any) -> ViewKey | None:
    if not isinstance(msg, dict) or msg.get("type") != "view":
        return None
    kind, robot = msg.get("kind"), msg.get("robot")
    if kind in ("complete", "local") and isinstance(robot, str) and robot:
        return (kind, robot)
    return None


def _default_view(state: DashboardState) -> ViewKey | None:
    views = state.views()
    return views[0] if views else None


class _Session:
    """One WebSocket client."""

    def __init__(self, ws: WebSocket, state: DashboardState, feed: MapFeed,
                 max_rate: float, stopping: asyncio.Event) -> None:
        self.ws = ws
        self.state = state
        self.feed = feed
        self.period = 1.0 / max_rate
        self.maps = ClientMaps()
        self.wake = asyncio.Event()
        self.stopping = stopping
        self.pinned = False

    async def receive(self) -> None:
        while True:
            text = await self.ws.receive_text()
            try:
                view = _parse_view(json.loads(text))
            except json.JSONDecodeError:
                continue
            if view is not None:
                self.maps.choose(view)
                self.pinned = True
                self.wake.set()

    async def push(self) -> None:
        sent_rev = -1
        sent_maps = -1
        while not self.stopping.is_set():
            snap = await asyncio.to_thread(self.state.snapshot)
            rev, map_rev = snap["revision"], snap["map_revision"]
            if not self.pinned:
                self.maps.choose(_default_view(self.state))
            view_changed = self.wake.is_set()
            self.wake.clear()
            if rev != sent_rev:
                snap["type"] = "state"
                await self.ws.send_text(json.dumps(snap, allow_nan=False, default=str))
                sent_rev = rev
            if map_rev != sent_maps or view_changed or self.maps.layout is None:
                frame = await asyncio.to_thread(self.maps.frame, self.feed)
                if frame is not None:
                    await self.ws.send_text(json.dumps(frame.header, allow_nan=False))
                    for t in frame.tiles:
                        await self.ws.send_bytes(pack_tile(frame.header["seq"], t))
                    sent_maps = map_rev
            await asyncio.sleep(self.period)
            if self.state.revision == rev and not self.wake.is_set():
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._changed(rev), timeout=1.0)

    async def _changed(self, rev: int) -> None:
        while (self.state.revision == rev and not self.wake.is_set()
               and not self.stopping.is_set()):
            await asyncio.sleep(self.period / 2)


async def _index(request: Request) -> Response:
    with resources.as_file(STATIC_DIR / "index.html") as path:
        return FileResponse(path, media_type="text/html")


class _Handlers:
    """The app's HTTP and WebSocket handlers, sharing one state and one map feed."""

    def __init__(self, state: DashboardState, max_rate: float) -> None:
        self.state = state
        self.feed = MapFeed(state)
        self.max_rate = max_rate
        self.stopping = asyncio.Event()

    async def api_state(self, request: Request) -> Response:
        """The state snapshot; with ``since``, once the revision moved past it (long poll)."""
        since = request.query_params.get("since")
        if since is not None:
            try:
                rev, wait = int(since), min(30.0, float(request.query_params.get("wait", 10)))
            except ValueError:
                return JSONResponse({"error": "since and wait must be numbers"},
                                    status_code=400)
            await asyncio.to_thread(self.state.wait_changed, rev, wait)
        return JSONResponse(await asyncio.to_thread(self.state.snapshot))

    async def api_map(self, request: Request) -> Response:
        """One map view as a PNG."""
        kind = request.path_params["kind"]
        robot = request.path_params["robot"]
        if kind not in ("complete", "local"):
            return JSONResponse({"error": f"unknown view {kind!r}"}, status_code=404)
        view = await asyncio.to_thread(self.state.map_view, (kind, robot))
        if view is None or view.grid.width == 0 or view.grid.height == 0:
            return JSONResponse({"error": f"no {kind} map of {robot!r}"}, status_code=404)
        png = await asyncio.to_thread(lambda: encode_png(grid_image(view.grid)))
        return Response(png, media_type="image/png")

    async def ws(self, ws: WebSocket) -> None:
        """One client's session: its view changes in, state and tiles out."""
        await ws.accept()
        session = _Session(ws, self.state, self.feed, self.max_rate, self.stopping)
        receiver = asyncio.create_task(session.receive())
        pusher = asyncio.create_task(session.push())
        try:
            done, _ = await asyncio.wait({receiver, pusher}, return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                exc = task.exception()
                if exc is not None and not isinstance(exc, WebSocketDisconnect | RuntimeError):
                    log.warning("dashboard client failed: %r", exc)
        finally:
            for task in (receiver, pusher):
                task.cancel()
            with contextlib.suppress(Exception):
                await ws.close()


def create_app(state: DashboardState, max_rate: float = 4.0) -> Starlette:
    """The ASGI app serving ``state``.

    Args:
        state: What to show.
        max_rate: Most pushes per second per client.

    Raises:
        ConfigError: ``max_rate`` is not positive.
    """
    if not max_rate > 0:
        raise ConfigError(f"max_rate must be positive, got {max_rate!r}")
    h = _Handlers(state, max_rate)
    with resources.as_file(STATIC_DIR) as static_path:
        static = StaticFiles(directory=static_path)
    app = Starlette(routes=[
        Route("/", _index),
        Route("/api/state", h.api_state),
        Route("/api/map/{kind}/{robot}.png", h.api_map),
        WebSocketRoute("/ws", h.ws),
        Mount("/static", static, name="static"),
    ])
    app.state.stopping = h.stopping
    app.state.dashboard = state
    return app
