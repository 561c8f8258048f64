"""The web console's HTTP side: the JSON API, the state stream and the page.

Everything the page shows and does goes through this API (documented in the README,
"Web console"):

=======================  ==========================================================
``GET /api/info``        the map's size and origin, the robot's outline, the missions
``GET /api/map.png``     the robot's map, north up
``GET /api/state``       the newest snapshot (:meth:`Console.state`)
``WS  /api/ws``          the snapshot, pushed every ``1 / STREAM_HZ`` s
``POST /api/goal``       ``{"x", "y", "th"}``: drive there (map frame)
``POST /api/pose``       ``{"x", "y", "th"}``: set the pose estimate
``POST /api/mission``    ``{"name"}``: start a mission (a shipped name or a path)
``POST /api/pause``      hold the robot; ``/api/resume`` lets it go on
``POST /api/abort``      end the mission or goal and stand by
``POST /api/reset``      reset the emergency stop
``POST /api/estop``      ``{"pressed"}``: the simulator's emergency button
=======================  ==========================================================

**Access.** Bound to loopback (the default) everything is open to the robot's own
computer. Bound beyond loopback, every command that can move the robot needs the
token (``Authorization: Bearer TOKEN``, or ``?token=TOKEN`` for the page and the
stream), and so does every read from another computer; reads from loopback stay open.
Errors are JSON, ``{"error": "..."}``: 400 for a malformed request, 401 without the
token, 409 for a command the robot cannot carry out now (with the reason).
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import ipaddress
import json
import math
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from navexec.executive.console.session import CommandError, Console

STATIC = Path(__file__).resolve().parent / "static"

#: Snapshots a second on the WebSocket.
STREAM_HZ = 5.0


def is_loopback(host: str | None) -> bool:
    """Whether ``host`` (an address or ``localhost``) is this computer's loopback."""
    if host in (None, ""):
        return False
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def create_app(console: Console, token: str | None = None) -> Starlette:
    """The console's web app over ``console``; ``token`` None: bound to loopback, open."""

    def _token_ok(headers: Any, query: Any) -> bool:
        given = query.get("token") or ""
        auth = headers.get("authorization") or ""
        if auth.lower().startswith("bearer "):
            given = auth[7:].strip()
        return token is not None and hmac.compare_digest(given.encode(), token.encode())

    def allowed(conn: Request | WebSocket, moves: bool) -> bool:
        if token is None:
            return True
        local = is_loopback(conn.client.host if conn.client else None)
        if local and not moves:
            return True
        return _token_ok(conn.headers, conn.query_params)

    async def page(request: Request) -> Response:
        if not allowed(request, moves=False):
            return _error(401, "this console needs its token: open it as /?token=TOKEN")
        return FileResponse(STATIC / "index.html")

    async def info(request: Request) -> Response:
        if not allowed(request, moves=False):
            return _error(401, "token required")
        return JSONResponse({**console.info(), "token_required": token is not None})

    async def map_png(request: Request) -> Response:
        if not allowed(request, moves=False):
            return _error(401, "token required")
        return Response(console.map_png(), media_type="image/png")

    async def state(request: Request) -> Response:
        if not allowed(request, moves=False):
            return _error(401, "token required")
        return JSONResponse(console.state())

    async def _body(request: Request) -> dict[str, Any]:
        raw = await request.body()
        if not raw:
            return {}
        try:
            data = json.loads(raw)
        except ValueError as exc:
            raise CommandError(f"the request body is not JSON: {exc}") from None
        if not isinstance(data, dict):
            raise CommandError(f"the request body must be a JSON object, got {type(data).__name__}")
        return data

    def _pose_args(data: dict[str, Any]) -> dict[str, float]:
        out = {}
        for key in ("x", "y", "th"):
            v = data.get(key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise CommandError(f"{key!r} must be a finite number, got {v!r}")
            out[key] = float(v)
        return out

    def command(name: str, args: Any = None, path: str | None = None) -> Route:
        async def handler(request: Request) -> Response:
            if not allowed(request, moves=True):
                return _error(401, "this command needs the console's token "
                                   "(Authorization: Bearer TOKEN)")
            try:
                data = await _body(request)
                kwargs = args(data) if args else {}
            except CommandError as exc:
                return _error(400, str(exc))
            try:
                done = await asyncio.to_thread(console.command, name, **kwargs)
            except CommandError as exc:
                return _error(409, str(exc))
            except TimeoutError:
                return _error(503, f"the robot did not take the {name} command in time")
            except Exception as exc:  # MissionError and the like: the reason, not a 500
                return _error(409, str(exc))
            return JSONResponse({"ok": True, **done})
        return Route(path or f"/api/{name}", handler, methods=["POST"])

    def _mission_args(data: dict[str, Any]) -> dict[str, Any]:
        name = data.get("name")
        if not isinstance(name, str) or not name.strip():
            raise CommandError(f"'name' must be a mission's name or path, got {name!r}")
        return {"mission": name}

    def _estop_args(data: dict[str, Any]) -> dict[str, Any]:
        pressed = data.get("pressed")
        if not isinstance(pressed, bool):
            raise CommandError(f"'pressed' must be true or false, got {pressed!r}")
        return {"pressed": pressed}

    async def stream(ws: WebSocket) -> None:
        if not allowed(ws, moves=False):
            await ws.close(code=4401)
            return
        await ws.accept()
        with contextlib.suppress(WebSocketDisconnect, RuntimeError):
            while True:
                await ws.send_text(json.dumps(console.state()))
                await asyncio.sleep(1.0 / STREAM_HZ)

    async def no_icon(request: Request) -> Response:
        return Response(status_code=204)

    routes = [
        Route("/", page),
        Route("/favicon.ico", no_icon),
        Route("/api/info", info),
        Route("/api/map.png", map_png),
        Route("/api/state", state),
        WebSocketRoute("/api/ws", stream),
        command("goal", _pose_args),
        command("pose", _pose_args),
        command("pause"), command("resume"), command("abort"), command("reset"),
        command("estop", _estop_args),
        command("start", _mission_args, path="/api/mission"),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ]
    return Starlette(routes=routes)
