"""The web side: a FastAPI app (live page + websocket, retrieval page + JSON API) served by
uvicorn in a background thread (no rclpy).

Live updates are pushed, not polled: a ViewerState change wakes the hub's task on the server's
event loop, which sends each connected page what changed: at most ``update_rate_hz`` images a
second per robot panel, and as many state messages (20 % tolerance for jitter). A map reaches the
page as soon as it arrives, after SETTLE_S (so that a map and the prediction published with it
make one image), unless the previous image went out less than 0.8 / update_rate_hz ago.
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import uvicorn
from fastapi import FastAPI, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from ctramp_viewer import render
from ctramp_viewer.protocol import Ping, ProtocolError, RateLimitedLog, Select, parse_client_message
from ctramp_viewer.stroke import StrokeError, validate_stroke
from ctramp_viewer.state import LAYER_LABELS, LAYERS, ViewerState

if TYPE_CHECKING:
    from ctramp_viewer.retrieval_engine import RetrievalEngine

STATIC_DIR = Path(__file__).resolve().parent / "static"
SEND_TIMEOUT_S = 2.0
SETTLE_S = 0.03
JITTER_FRACTION = 0.2


@dataclass(eq=False)  # hashed by identity: the hub keeps a set of them
class Client:
    ws: WebSocket
    selected: dict[str, str] = field(default_factory=dict)
    sent_versions: dict[tuple[str, str], int] = field(default_factory=dict)
    map_slot_s: dict[str, float] = field(default_factory=dict)  # earliest next map send per robot
    sent_revision: int = -1
    state_slot_s: float = 0.0


class LiveHub:
    """Pushes ViewerState to every connected live page."""

    def __init__(self, state: ViewerState, update_rate_hz: float = 2.0,
                 log: Callable[[str], None] = print) -> None:
        if not update_rate_hz > 0:
            raise ValueError(f"update_rate_hz must be > 0, got {update_rate_hz}")
        self.state, self.min_interval_s, self.log = state, 1.0 / update_rate_hz, log
        self.update_rate_hz = update_rate_hz
        self.clients: set[Client] = set()
        self.loop: asyncio.AbstractEventLoop | None = None
        self.wake: asyncio.Event | None = None
        self.bad_messages = RateLimitedLog(lambda text: log(f"dropped a websocket message: {text}"))
        state.on_change = self.notify

    def notify(self, _robot: str | None = None) -> None:
        """Thread-safe: called from the ROS thread on every state change."""
        loop, wake = self.loop, self.wake
        if loop is not None and wake is not None and not wake.is_set() and not loop.is_closed():
            loop.call_soon_threadsafe(wake.set)  # one loop wake-up per burst of changes

    async def run(self) -> None:
        self.loop, self.wake = asyncio.get_running_loop(), asyncio.Event()
        while True:
            await self.wake.wait()
            await asyncio.sleep(SETTLE_S)  # one image for updates that come together (map + prediction)
            self.wake.clear()
            next_due = None
            for client in list(self.clients):
                due = await self._push(client)
                if due is not None:
                    next_due = due if next_due is None else min(next_due, due)
            if next_due is not None:
                self.loop.call_later(max(0.0, next_due - time.monotonic()), self.wake.set)

    async def _send(self, client: Client, body: dict) -> bool:
        try:
            await asyncio.wait_for(client.ws.send_text(json.dumps(body)), SEND_TIMEOUT_S)
            return True
        except Exception:  # noqa: BLE001 - a page that went away or stalls is dropped
            self.clients.discard(client)
            return False

    def _next_slot(self, slot: float, now: float) -> float:  # noqa: ARG002
        """Earliest next send: 1 / update_rate_hz after this one, less JITTER_FRACTION of it, so
        input that arrives at update_rate_hz with some jitter is never held back (a strict
        limit at exactly the input rate locks onto a lag of up to one period)."""
        return now + (1.0 - JITTER_FRACTION) * self.min_interval_s

    async def _push(self, client: Client) -> float | None:
        """Send what changed; return when something held back by the rate limit is due."""
        now, due = time.monotonic(), None
        if self.state.revision != client.sent_revision:
            if now >= client.state_slot_s:
                client.sent_revision, client.state_slot_s = self.state.revision, self._next_slot(client.state_slot_s, now)
                if not await self._send(client, self.state.snapshot()):
                    return None
            else:
                due = client.state_slot_s
        for robot in sorted(self.state.robots):
            layer = client.selected.get(robot, "working")
            version = self.state.layer_version(robot, layer)
            if client.sent_versions.get((robot, layer)) == version:
                continue
            slot = client.map_slot_s.get(robot, 0.0)
            if now < slot:
                due = min(due or float("inf"), slot)
                continue
            version, png, stamp = self.state.layer_image(robot, layer)
            client.sent_versions[(robot, layer)], client.map_slot_s[robot] = version, self._next_slot(slot, now)
            body = {"type": "map", "robot": robot, "layer": layer, "version": version, "stamp_s": stamp,
                    "image": render.png_data_url(png) if png is not None else None}
            if not await self._send(client, body):
                return None
        return due

    def hello(self) -> dict:
        return {"type": "hello", "layers": list(LAYERS), "layer_labels": LAYER_LABELS,
                "height_max_m": render.HEIGHT_MAX_M, "update_rate_hz": self.update_rate_hz,
                "colorbar": render.png_data_url(render.colorbar_png())}

    async def serve(self, ws: WebSocket) -> None:
        await ws.accept()
        client = Client(ws)
        if not await self._send(client, self.hello()):
            return
        self.clients.add(client)
        self.notify()
        try:
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    break
                raw = msg.get("text") if msg.get("text") is not None else msg.get("bytes", b"")
                try:
                    cmd = parse_client_message(raw, set(self.state.robots), LAYERS)
                except ProtocolError as exc:
                    self.bad_messages(str(exc))
                    await self._send(client, {"type": "error", "message": f"message dropped: {exc}"})
                    continue
                if isinstance(cmd, Select):
                    client.selected[cmd.robot] = cmd.layer
                    client.sent_versions.pop((cmd.robot, cmd.layer), None)  # the page needs it again
                    client.map_slot_s.pop(cmd.robot, None)
                    self.notify()
                elif isinstance(cmd, Ping):
                    await self._send(client, {"type": "pong", "t": cmd.t})
        except WebSocketDisconnect:
            pass
        finally:
            self.clients.discard(client)


def create_app(hub: LiveHub | None = None, engine: "RetrievalEngine | None" = None,
               default_k: int = 10) -> FastAPI:
    """The app: ``/`` is the live page when there is a hub, else the retrieval page."""

    @contextlib.asynccontextmanager
    async def lifespan(_app: FastAPI):
        task = asyncio.create_task(hub.run()) if hub is not None else None
        yield
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    app = FastAPI(title="CTrAMP viewer", lifespan=lifespan, docs_url=None, redoc_url=None)
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    @app.get("/")
    def index() -> FileResponse:
        return FileResponse(STATIC_DIR / ("live.html" if hub is not None else "retrieval.html"))

    @app.get("/healthz")
    def healthz() -> dict:
        return {"ok": True, "live": hub is not None, "retrieval": engine is not None}

    if hub is not None:
        @app.get("/live")
        def live_page() -> FileResponse:
            return FileResponse(STATIC_DIR / "live.html")

        @app.get("/api/state")
        def api_state() -> dict:
            return hub.state.snapshot()

        @app.websocket("/ws")
        async def ws_endpoint(ws: WebSocket) -> None:
            await hub.serve(ws)

    if engine is not None:
        _add_retrieval_routes(app, engine, default_k)
    return app


def _add_retrieval_routes(app: FastAPI, engine: "RetrievalEngine", default_k: int) -> None:
    def bad(message: str, status: int = 400) -> JSONResponse:
        return JSONResponse({"error": message}, status_code=status)

    async def body_of(request: Request) -> dict | None:
        try:
            body = await request.json()
        except (ValueError, UnicodeDecodeError):
            return None
        return body if isinstance(body, dict) else None

    @app.get("/retrieval")
    def retrieval_page() -> FileResponse:
        return FileResponse(STATIC_DIR / "retrieval.html")

    @app.get("/api/pool")
    def pool_info() -> dict:
        return {"size": len(engine.pool), "size_m": engine.size_m, "methods": list(engine.predictors),
                "description": engine.pool.description, "k": default_k}

    @app.get("/api/pool/{index}.png")
    def pool_map(index: int) -> Response:
        if not 0 <= index < len(engine.pool):
            return bad(f"no pool map {index} (0..{len(engine.pool) - 1})", 404)
        return Response(engine.pool_map_png(index, with_trajectory=True), media_type="image/png")

    @app.post("/api/retrieve")
    async def retrieve(request: Request) -> Any:
        body = await body_of(request)
        if body is None:
            return bad("The request must be a JSON object with 'points'.")
        k = body.get("k", default_k)
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= 100:
            return bad("k must be an integer from 1 to 100.")
        try:
            stroke = validate_stroke(body.get("points"), engine.size_m)
        except StrokeError as exc:
            return bad(str(exc))
        return await asyncio.to_thread(engine.retrieval_answer, stroke, k)

    @app.post("/api/whatif")
    async def what_if(request: Request) -> Any:
        body = await body_of(request)
        if body is None:
            return bad("The request must be a JSON object with 'points' and 'observer_index'.")
        index = body.get("observer_index")
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(engine.pool):
            return bad(f"observer_index must be a pool map, 0..{len(engine.pool) - 1}.")
        try:
            stroke = validate_stroke(body.get("points"), engine.size_m)
        except StrokeError as exc:
            return bad(str(exc))
        return await asyncio.to_thread(engine.what_if_answer, index, stroke)


class WebServer:
    """uvicorn on a socket bound here (so a busy port is a clear error), in its own thread."""

    def __init__(self, app: FastAPI, host: str = "127.0.0.1", port: int = 8080) -> None:
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((host, port))
            self.sock.listen(128)  # now a second viewer on this port fails here, not later
        except OSError as exc:
            self.sock.close()
            raise ValueError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        self.host, self.port = host, int(self.sock.getsockname()[1])
        # no per-message deflate: the frames are mostly base64 PNG, which it cannot shrink
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning", ws="websockets-sansio",
                                                    ws_per_message_deflate=False, lifespan="on",
                                                    access_log=False))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]},
                                       name="ctramp-viewer-web", daemon=True)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self, timeout_s: float = 15.0) -> None:
        self.thread.start()
        deadline = time.monotonic() + timeout_s
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError(f"the web server did not start on {self.url}")
            time.sleep(0.02)

    def stop(self, timeout_s: float = 5.0) -> None:
        self.server.should_exit = True
        if self.thread.is_alive():
            self.thread.join(timeout_s)
        self.sock.close()
