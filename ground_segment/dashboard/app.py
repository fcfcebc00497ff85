"""The dashboard's web application (FastAPI): the page, its live updates and the UAV commands.

- ``GET /``: the page; ``/static/*`` its script and style, all served from this package (no CDN).
- ``WS /ws``: the :class:`.live.LiveView` sections as JSON, each when it changes (the fleet every push),
  at most every ``push_s`` seconds.
- ``GET /api/state``: every section once, as JSON.
- ``GET /api/frame/{uav}/{camera}/{raw|stabilised}.jpg``: the camera's latest image as a JPEG
  (infrared in colour), received from the first ask until nobody has asked for a while (:mod:`.watched`);
  ``GET /api/map.png``: the terrain map, unseen cells transparent.
- ``POST /api/command``: a Command for a UAV (JSON: uav, verb, camera, pan_deg, tilt_deg, target_enu_m,
  dwell_s, wait_s), answered with the agent's acknowledgement and the stores that have the command on
  disk. Refused commands are counted under errors/dashboard.

Every request passes :class:`.guard.Guard` first (its Host, its Origin, and beyond loopback the token).
"""

from __future__ import annotations

import asyncio
import functools
import time
import uuid
from importlib import resources
from typing import Annotated, Literal

from fastapi import FastAPI, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field, ValidationError

from bbcs import messages as m
from bbcs.codec import validation_summary
from ground_segment.control import send_command
from ground_segment.core.display import infrared_jpeg, map_png
from ground_segment.errors import NobodyListens, NotWatchable, TooManyWatched, UndisplayableImage
from ground_segment.dashboard.guard import Guard, allowed_hosts
from ground_segment.dashboard.live import LiveView

STATIC = resources.files("ground_segment.dashboard") / "static"
NO_CACHE = {"Cache-Control": "no-store"}


class CommandRequest(BaseModel):
    """What the page's command form sends."""

    uav: str
    verb: str
    camera: str | None = None
    pan_deg: float | None = None
    tilt_deg: float | None = None
    target_enu_m: tuple[float, float, float] | None = None
    dwell_s: float | None = None
    wait_s: Annotated[float, Field(ge=0.1, le=30.0, allow_inf_nan=False)] = 10.0
    """How long to wait for the UAV's acknowledgement, seconds."""


@functools.lru_cache(maxsize=64)
def _infrared(png: bytes) -> bytes:
    return infrared_jpeg(png)


@functools.lru_cache(maxsize=2)
def _map(stamp_ns: int, jpeg: bytes, coverage: bytes | None) -> bytes:
    return map_png(jpeg, coverage)


def create_app(view: LiveView, *, push_s: float = 0.5, hosts: frozenset[str] | None = None,
               token: str | None = None) -> FastAPI:
    """The dashboard over ``view``, whose board also carries the commands. ``hosts``: the Host headers it
    answers (default: loopback on port 8080); ``token``: what commands must carry (beyond loopback)."""
    app = FastAPI(title="COMETS-Z dashboard", docs_url=None, redoc_url=None)
    app.mount("/static", StaticFiles(directory=str(STATIC)), name="static")
    board = view.board
    app.add_middleware(Guard, hosts=hosts or allowed_hosts("127.0.0.1", 8080), token=token,
                       refused=lambda reason: board.report_problem("dashboard request", "refused_request", reason))

    @app.exception_handler(RequestValidationError)
    def invalid_request(request: Request, exc: RequestValidationError) -> JSONResponse:
        reasons = "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors()[:3])
        board.report_problem(f"dashboard {request.url.path}", "invalid_request", reasons)
        return JSONResponse({"detail": reasons}, status_code=422)

    @app.get("/")
    def page() -> FileResponse:
        return FileResponse(str(STATIC / "index.html"), headers=NO_CACHE)

    @app.get("/api/state")
    def state() -> dict:
        return {"mission": board.mission, **view.changes({})}

    @app.websocket("/ws")
    async def live(socket: WebSocket) -> None:
        await socket.accept()
        seen: dict[str, int] = {}
        try:
            await socket.send_json({"mission": board.mission})
            while True:
                await socket.send_json(await run_in_threadpool(view.changes, seen))
                await asyncio.sleep(push_s)            # pacing: changes in between go out together
        except WebSocketDisconnect:
            return

    @app.get("/api/frame/{uav}/{camera}/{kind}.jpg")
    def frame(uav: str, camera: str, kind: Literal["raw", "stabilised"]) -> Response:
        try:
            image = view.images.latest(uav, camera, kind)
        except NotWatchable as exc:
            board.report_problem("dashboard images", "not_watched", str(exc))
            raise HTTPException(503 if isinstance(exc, TooManyWatched) else 404, str(exc)) from None
        if image is None:
            raise HTTPException(404, f"no {kind} frame of {uav}/{camera} yet")
        data = image.data
        if image.encoding is m.ImageEncoding.PNG:
            try:
                data = _infrared(image.data)
            except UndisplayableImage as exc:
                raise HTTPException(422, f"{uav}/{camera} frame {image.seq}: {exc}") from None
        return Response(data, media_type="image/jpeg", headers={**NO_CACHE, "X-Seq": str(image.seq)})

    @app.get("/api/map.png")
    def terrain_map() -> Response:
        terrain = view.terrain
        if terrain is None:
            raise HTTPException(404, "no terrain map yet")
        try:
            data = _map(terrain.stamp_ns, terrain.data, terrain.coverage_png)
        except UndisplayableImage as exc:
            raise HTTPException(422, f"terrain map: {exc}") from None
        return Response(data, media_type="image/png", headers=NO_CACHE)

    @app.post("/api/command")
    def command(request: CommandRequest) -> dict:
        try:
            message = m.Command(stamp_ns=time.time_ns(), uav=request.uav, verb=request.verb,
                                command_id=f"dash-{uuid.uuid4().hex[:12]}", issuer="dashboard",
                                camera=request.camera or None, pan_deg=request.pan_deg, tilt_deg=request.tilt_deg,
                                target_enu_m=request.target_enu_m, dwell_s=request.dwell_s)
        except ValidationError as exc:
            reason = validation_summary(exc)
            board.report_problem("dashboard command", "invalid_command", reason)
            raise HTTPException(422, reason) from None
        try:
            sent = send_command(board, message, request.wait_s)
        except NobodyListens as exc:
            raise HTTPException(503, str(exc)) from None
        ack = sent.ack
        if ack is None:
            raise HTTPException(504, f"no acknowledgement from {request.uav} within {request.wait_s:g} s")
        view.record_ack(ack)
        return {"command_id": ack.command_id, "uav": ack.uav, "verb": ack.verb.value, "status": ack.status.value,
                "reason": ack.reason, "stored_in": list(sent.stored_in)}

    return app
