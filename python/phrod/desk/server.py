"""The desk's web server: FastAPI (on Starlette) routes over a Desk, served by uvicorn.

REST (the contract of issue 20; the page uses the same calls): ``GET /`` the page, ``GET
/api/state``, ``POST /api/start``, ``/api/stop``, ``/api/reset``, ``/api/gains`` {Kt, bt,
confirm}, ``/api/setpoint`` {x_um, y_um}, ``/api/law`` {law, Kt?, bt?}, ``/api/scan``
{pattern, ...}, ``/api/stability`` {Kt, bt}, ``/api/record`` {action: start|stop}, ``GET
/api/records/NAME`` (download). A refused request answers 4xx with ``{"error": reason}``.

WebSocket ``/ws``: the server sends ``{"type": "hello", "role": "control"|"read-only",
"token"?}`` then frames ``{"type": "frame", "seq", "sent_monotonic_s", "samples": {...},
"state": {...}}`` at up to ``frame_rate_hz``; a client may send ``{"type": "ack", "seq"}``
(the server then measures the round trip from the newest sample in the loop to the page's ack)
and ``{"type": "take_control"}``. Commands carry the controller's token in the header
``X-Desk-Token``; while a client holds control, the others are read-only (403).
"""

import asyncio
import contextlib
import ipaddress
import itertools
import json
import time
from pathlib import Path
from typing import Optional

from ..checks import check_number
from .session import Desk, DeskError

STATIC = Path(__file__).with_name("static")
LOOPBACK_HOSTS = {"127.0.0.1", "::1", "localhost"}


def plotly_js_path() -> Path:
    """plotly.min.js from the installed ``plotly`` wheel's package data (vendored: the page
    needs no internet)."""
    import plotly

    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: reinstall plotly (pip install plotly)")
    return path


def is_loopback(host: str) -> bool:
    if host in LOOPBACK_HOSTS:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class LatencyMeter:
    """Sample-in-loop to page-ack round trips, s (the page acknowledges each frame)."""

    def __init__(self, keep: int = 2000):
        self.keep = keep
        self.values = []

    def add(self, value: float) -> None:
        self.values.append(value)
        if len(self.values) > self.keep:
            del self.values[: len(self.values) - self.keep]

    def summary(self) -> dict:
        import numpy as np

        if not self.values:
            return {"count": 0}
        v = np.asarray(self.values)
        return {"count": int(v.size), "median_ms": float(np.median(v) * 1e3),
                "p95_ms": float(np.percentile(v, 95) * 1e3), "max_ms": float(v.max() * 1e3)}


class Channel:
    """One WebSocket client's outbox: the samples not yet sent, merged into its next frame.
    A client that acknowledges frames gets at most WINDOW unacknowledged ones, so a slow page
    receives fewer, larger frames instead of a backlog in the socket's buffers (which would
    delay what it shows by seconds); a client that never acknowledges gets every frame."""

    WINDOW = 2
    MAX_SAMPLES = 5000  # a stalled client keeps the newest 50 s (100 samples/s)

    def __init__(self):
        self.samples = None
        self.state = None
        self.messages = []
        self.wake = asyncio.Event()
        self.seq = 0
        self.acked = 0
        self.acknowledges = False
        self.sent = {}  # seq -> the newest sample's monotonic stamp in that frame

    def add(self, samples: dict, state: dict) -> None:
        if self.samples is None:
            self.samples = {key: list(value) for key, value in samples.items()}
        else:
            for key, value in samples.items():
                merged = self.samples[key]
                merged.extend(value)
                del merged[:max(0, len(merged) - self.MAX_SAMPLES)]
        self.state = state
        self.wake.set()

    def say(self, message: dict) -> None:
        self.messages.append(json.dumps(message))
        self.wake.set()

    def frame_due(self) -> bool:
        return self.state is not None and (not self.acknowledges or
                                           self.seq - self.acked < self.WINDOW)

    def frame(self) -> str:
        self.seq += 1
        stamps = self.samples["monotonic_s"]
        if stamps:
            self.sent[self.seq] = stamps[-1]
            for old in [key for key in self.sent if key < self.seq - 100]:
                del self.sent[old]
        text = json.dumps({"type": "frame", "seq": self.seq,
                           "sent_monotonic_s": time.monotonic(), "samples": self.samples,
                           "state": self.state})
        self.samples, self.state = None, None
        return text

    def acknowledge(self, seq) -> Optional[float]:
        """The sample-to-ack time of frame ``seq``, s (None for an unknown frame)."""
        self.acknowledges = True
        if isinstance(seq, int):
            self.acked = max(self.acked, seq)
        self.wake.set()
        stamp = self.sent.pop(seq, None) if isinstance(seq, int) else None
        return None if stamp is None else time.monotonic() - stamp


def make_app(desk: Desk, *, frame_rate_hz: float = 50.0):
    """The FastAPI application over ``desk``; frames at up to ``frame_rate_hz`` (1-200)."""
    # Imported here: phrod's command line loads without the desk's optional dependencies.
    from fastapi import FastAPI, Request, WebSocket, WebSocketDisconnect
    from fastapi.responses import FileResponse, HTMLResponse, JSONResponse

    if not (1.0 <= float(frame_rate_hz) <= 200.0):
        raise ValueError(f"frame_rate_hz = {frame_rate_hz} is invalid: must be in [1, 200]")
    clients = {}  # client id -> Channel
    latency = LatencyMeter()
    counter = itertools.count(1)
    frame_stats = {"frames": 0, "started": time.monotonic()}

    async def broadcaster():
        interval = 1.0 / frame_rate_hz
        while True:
            began = time.monotonic()
            # Wait (in a worker thread, the GIL released) for a sample, at most a frame.
            await asyncio.to_thread(desk.rig.wait_for_samples, 1, interval)
            samples = desk.drain()
            state = desk.state()
            for channel in list(clients.values()):
                channel.add(samples, state)
            frame_stats["frames"] += 1
            await asyncio.sleep(max(0.0, interval - (time.monotonic() - began)))

    @contextlib.asynccontextmanager
    async def lifespan(app):
        task = asyncio.create_task(broadcaster())
        try:
            yield
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    app = FastAPI(title="phrod desk", lifespan=lifespan)
    app.state.desk = desk
    app.state.latency = latency
    app.state.clients = clients

    def refused(error: Exception) -> JSONResponse:
        status = getattr(error, "status", 400)
        detail = getattr(error, "detail", {})
        return JSONResponse({"error": str(error), **detail}, status_code=status)

    async def body(request: Request) -> dict:
        try:
            data = await request.json()
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise DeskError("the request body is not JSON") from None
        if not isinstance(data, dict):
            raise DeskError("the request body must be a JSON object")
        return data

    def command(handler):
        """A POST route: the control token checked, ValueError -> 400 (DeskError: its
        status), RuntimeError (the loop's state) -> 409."""
        async def route(request: Request):
            try:
                desk.check_control(request.headers.get("x-desk-token"))
                data = await body(request) if await request.body() else {}
                result = await asyncio.to_thread(handler, data)
                return JSONResponse({"ok": True, **(result or {}), "state": desk.state()})
            except DeskError as error:
                return refused(error)
            except ValueError as error:
                return refused(error)
            except RuntimeError as error:
                return JSONResponse({"error": str(error)}, status_code=409)
        return route

    def field(data: dict, name: str):
        if name not in data:
            raise DeskError(f"{name} is missing from the request")
        return data[name]

    def gains(data):
        return {"stability": desk.set_gains(field(data, "Kt"), field(data, "bt"),
                                            confirm=bool(data.get("confirm", False)))}

    def stability(data):
        kt = check_number("Kt", field(data, "Kt"), "N/m", low=0.0, low_open=True)
        bt = check_number("bt", field(data, "bt"), "N s/m", low=0.0)
        return {"stability": desk.stability(kt, bt, data.get("law"))}

    def law(data):
        given = ("Kt" in data) or ("bt" in data)
        desk.set_law(str(field(data, "law")),
                     (field(data, "Kt"), field(data, "bt")) if given else None)

    def scan(data):
        options = {key: data[key] for key in ("amplitude_um", "duration_s", "frequency_x_hz",
                                              "frequency_y_hz", "turns", "repeat") if key in data}
        desk.set_scan(str(field(data, "pattern")), **options)

    def record(data):
        action = field(data, "action")
        if action == "start":
            desk.start_recording()
            return {}
        if action == "stop":
            return {"record": desk.stop_recording()}
        raise DeskError(f"action = {action!r} is invalid: use 'start' or 'stop'")

    routes = {
        "start": lambda data: desk.start(),
        "stop": lambda data: desk.stop(),
        "reset": lambda data: desk.reset_fault(),
        "gains": gains,
        "setpoint": lambda data: desk.set_setpoint(field(data, "x_um"), field(data, "y_um")),
        "law": law,
        "scan": scan,
        "record": record,
    }
    for name, handler in routes.items():
        app.add_api_route(f"/api/{name}", command(handler), methods=["POST"])

    @app.post("/api/stability")
    async def stability_route(request: Request):
        try:
            return JSONResponse(await asyncio.to_thread(stability, await body(request)))
        except ValueError as error:
            return refused(error)

    @app.get("/")
    async def page():
        return HTMLResponse((STATIC / "index.html").read_text(encoding="utf-8"))

    @app.get("/static/desk.js")
    async def script():
        return FileResponse(STATIC / "desk.js", media_type="text/javascript")

    @app.get("/static/plotly.min.js")
    async def plotly():
        return FileResponse(plotly_js_path(), media_type="text/javascript")

    @app.get("/api/state")
    async def state():
        return desk.state()

    @app.get("/api/latency")
    async def latency_route():
        elapsed = time.monotonic() - frame_stats["started"]
        return {"page_round_trip": latency.summary(), "frames": frame_stats["frames"],
                "frame_rate_hz": frame_stats["frames"] / elapsed if elapsed > 0 else 0.0,
                "clients": len(clients)}

    @app.get("/api/records/{name}")
    async def download(name: str):
        path = desk.records.get(name)
        if path is None:
            return JSONResponse({"error": f"no record {name!r}: the records are "
                                 f"{sorted(desk.records)}"}, status_code=404)
        return FileResponse(path, media_type="text/csv", filename=name)

    @app.websocket("/ws")
    async def websocket(socket: WebSocket):
        await socket.accept()
        client = f"ws-{next(counter)}"
        channel = Channel()
        clients[client] = channel
        token = desk.take_control(client)
        channel.say({"type": "hello", "client": client,
                     "role": "control" if token else "read-only", "token": token})

        async def sender():
            while True:
                await channel.wake.wait()
                channel.wake.clear()
                while channel.messages:
                    await socket.send_text(channel.messages.pop(0))
                if channel.frame_due():
                    await socket.send_text(channel.frame())

        async def receiver():
            nonlocal token
            while True:
                message = json.loads(await socket.receive_text())
                kind = message.get("type") if isinstance(message, dict) else None
                if kind == "ack":
                    delay = channel.acknowledge(message.get("seq"))
                    if delay is not None:
                        latency.add(delay)
                elif kind == "take_control":
                    token = desk.take_control(client) or token
                    channel.say({"type": "hello", "client": client,
                                 "role": "control" if token else "read-only", "token": token})

        tasks = [asyncio.create_task(sender()), asyncio.create_task(receiver())]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        except WebSocketDisconnect:
            pass
        finally:
            for task in tasks:
                task.cancel()
            for task in tasks:
                with contextlib.suppress(BaseException):
                    await task
            clients.pop(client, None)
            if desk.release_control(client):
                # The oldest page still open becomes the controller; it learns from a hello.
                for other, other_channel in list(clients.items()):
                    promoted = desk.take_control(other)
                    if promoted:
                        other_channel.say({"type": "hello", "client": other,
                                           "role": "control", "token": promoted})
                        break

    return app


#: uvicorn's WebSocket implementation: the websockets library's sans-I/O core (its legacy
#: server, uvicorn's "websockets", is deprecated).
WS_IMPLEMENTATION = "websockets-sansio"


def serve(desk: Desk, *, host: str = "127.0.0.1", port: int = 8765,
          frame_rate_hz: float = 50.0, log_level: str = "warning") -> None:
    """Runs the desk's server until interrupted (uvicorn), then stops the loop."""
    import uvicorn

    app = make_app(desk, frame_rate_hz=frame_rate_hz)
    try:
        # A bounded graceful shutdown: Ctrl-C must stop the desk even with pages open.
        uvicorn.run(app, host=host, port=port, log_level=log_level, ws=WS_IMPLEMENTATION,
                    timeout_graceful_shutdown=1.0)
    finally:
        desk.close()


class BackgroundServer:
    """The desk's server in a background thread (tests, benchmarks): ``with
    BackgroundServer(app) as url:`` serves on 127.0.0.1 at a free port until the block ends."""

    def __init__(self, app, host: str = "127.0.0.1", port: int = 0):
        import uvicorn

        config = uvicorn.Config(app, host=host, port=port, log_level="warning",
                                ws=WS_IMPLEMENTATION, lifespan="on")
        self.server = uvicorn.Server(config)
        self.thread = None

    def __enter__(self) -> str:
        import threading

        self.thread = threading.Thread(target=self.server.run, name="desk-server", daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 20.0
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the desk's server did not start")
            time.sleep(0.02)
        host, port = self.server.servers[0].sockets[0].getsockname()[:2]
        return f"http://{host}:{port}"

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10.0)


def bind_warning(host: str) -> Optional[str]:
    """The warning a bind address beyond the loopback gets (None for the loopback)."""
    if is_loopback(host):
        return None
    return (f"warning: the desk listens on {host}, beyond this machine: it has no "
            "authentication, anyone who reaches the port can drive the rig")
