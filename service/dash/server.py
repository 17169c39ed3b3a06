"""``fusewatch dash``: serves the page, a server-sent event stream, and the images.

The dashboard is a subscriber like any other: it listens to ``fusewatch/*/...``, so every robot
reachable on the bus can be picked. Its Zenoh session keeps retrying its endpoint, so it comes
back by itself when the service restarts; the page's EventSource reconnects to it likewise.

On loopback (the default) anyone on this machine may look. Served on another interface, every
request needs the dashboard's token: in the address once (``/?token=...``, which sets a cookie
for the page's own requests), in that cookie, or as ``Authorization: Bearer ...``.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import logging
import secrets
import threading
import time
from collections.abc import Callable
from http.cookies import SimpleCookie
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import parse_qs, urlparse

from service import keys
from service.config.fleet import FLEET_NAME
from service.dash.state import DashState
from service.runtime.process import Process

logger = logging.getLogger(__name__)

KEYS = ["people", "health/*", "radar/targets", "radar/range_doppler", "terrain"]
FUSED = "fusewatch/*/fused/*"
FUSED_IDLE_S = 5.0  # stop taking fused frames (3-4 MB each) when no page has asked for one lately
COOKIE = "fusewatch_token"
COMMON_CSS = resources.files("service.dash").joinpath("common.css").read_bytes()


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def dashboard_token(host: str, given: str | None) -> str | None:
    """The token requests must carry: the one given, a new one off loopback, none on loopback."""
    if given:
        return given
    return None if is_loopback(host) else secrets.token_urlsafe(18)


class DashHandler(BaseHTTPRequestHandler):
    """The page, the event stream and the images; make_handler gives it the dashboard's state."""

    protocol_version = "HTTP/1.1"
    state: DashState
    page: bytes
    stop: threading.Event
    token: str | None = None
    fleet_page: bytes = b""
    history: Callable[[str], dict[str, Any]]

    def log_message(self, fmt: str, *args: object) -> None:
        logger.debug(fmt, *args)

    def _send(self, code: int, ctype: str, body: bytes) -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _fleet_history(self, query: dict[str, list[str]]) -> None:
        """The fleet's stored sightings (its q/history) for the page's time slider."""
        params = ";".join(f"{k}={v[0]}" for k, v in query.items() if k in ("since", "until", "robot", "near", "limit"))
        try:
            body = self.history(params)
        except ValueError as exc:
            self._send(400, "text/plain; charset=utf-8", str(exc).encode())
            return
        self._send(200, "application/json", json.dumps(body).encode())

    def _image(self, ctype: str, img: bytes | None, key: str) -> None:
        """The image, or 204 with the key it waits for (the page says so instead of a broken image)."""
        if img:
            self._send(200, ctype, img)
            return
        self.send_response(204)
        self.send_header("X-Waiting-For", key)
        self.send_header("Cache-Control", "no-store")
        self.end_headers()

    def _token_ok(self, query: dict[str, list[str]]) -> bool:
        token = self.token
        if token is None:
            return True
        offered = [query.get("token", [""])[0]]
        auth = self.headers.get("Authorization", "")
        if auth.startswith("Bearer "):
            offered.append(auth[7:])
        cookie = SimpleCookie(self.headers.get("Cookie", ""))
        if COOKIE in cookie:
            offered.append(cookie[COOKIE].value)
        return any(o and hmac.compare_digest(o.encode(), token.encode()) for o in offered)

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        url = urlparse(self.path)
        query = parse_qs(url.query)
        if url.path == "/common.css":  # the pages' shared style: nothing of the robot's, no token needed
            self._send(200, "text/css; charset=utf-8", COMMON_CSS)
            return
        if not self._token_ok(query):
            self._send(401, "text/plain; charset=utf-8", b"this dashboard needs its token: open the address "
                                                          b"`fusewatch dash` printed (with ?token=...)\n")
            return
        robot = query.get("robot", [None])[0] or None
        if url.path in ("/", "/index.html"):
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(self.page)))
            self.send_header("Cache-Control", "no-store")
            if self.token is not None:  # the page's own requests (events, images) carry it from here on
                self.send_header("Set-Cookie", f"{COOKIE}={self.token}; HttpOnly; SameSite=Strict; Path=/")
            self.end_headers()
            self.wfile.write(self.page)
        elif url.path == "/fleet":
            self._send(200, "text/html; charset=utf-8", self.fleet_page)
        elif url.path == "/api/fleet":
            self._send(200, "application/json", json.dumps(self.state.fleet_snapshot()).encode())
        elif url.path == "/api/fleet/history":
            self._fleet_history(query)
        elif url.path == "/api/state":
            self._send(200, "application/json", json.dumps(self.state.snapshot(robot)).encode())
        elif url.path == "/events":
            self._events(robot)
        elif url.path == "/fused.jpg":
            self.state.fused_wanted = time.monotonic()
            self._image("image/jpeg", self.state.fused_jpeg(robot), keys.key(robot or "*", keys.fused("*")))
        elif url.path == "/terrain.png":
            self._image("image/png", self.state.terrain_png(robot), keys.key(robot or "*", keys.TERRAIN))
        elif url.path == "/rdmap.png":
            self._image("image/png", self.state.rdmap_png(robot), keys.key(robot or "*", keys.RADAR_RDMAP))
        else:
            self._send(404, "text/plain", b"not found")

    def _events(self, robot: str | None) -> None:
        self.send_response(200)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "keep-alive")
        self.end_headers()
        try:
            while not self.stop.is_set():
                data = json.dumps(self.state.snapshot(robot))
                self.wfile.write(f"retry: 1000\ndata: {data}\n\n".encode())
                self.wfile.flush()
                time.sleep(0.25)  # 4 updates a second is what a person can read
        except (BrokenPipeError, ConnectionResetError):
            pass


def make_handler(state: DashState, page: bytes, stop: threading.Event, token: str | None = None,
                 fleet_page: bytes = b"", history: Callable[[str], dict[str, Any]] | None = None
                 ) -> type[BaseHTTPRequestHandler]:
    def no_fleet(_params: str) -> dict[str, Any]:
        raise ValueError("no fleet server to ask")

    attrs = {"state": state, "page": page, "stop": stop, "token": token, "fleet_page": fleet_page,
             "history": staticmethod(history or no_fleet)}
    return type("Handler", (DashHandler,), attrs)


def fleet_history(node: Process, fleet: str) -> Callable[[str], dict[str, Any]]:
    """Ask the fleet's q/history; its error reply becomes a ValueError (the page's 400)."""
    from schemas import FleetHistory

    def ask(params: str) -> dict[str, Any]:
        for _, env in node.bus.get(f"{keys.key(fleet, 'q/history')}?{params}", timeout=5.0):
            if isinstance(env, str):
                raise ValueError(env)
            if isinstance(env.body, FleetHistory):  # the page reads records (the wire has columns)
                return {"records": [r.model_dump(mode="json") for r in env.body.records()],
                        "truncated": env.body.truncated}
        raise ValueError(f"no answer from {keys.key(fleet, 'q/history')} (is `fusewatch fleet` running?)")

    return ask


def ask_fleet_zones(node: Process, state: DashState) -> None:
    """The zones' polygons, from the fleet server's q/config, for the fleet page's map."""
    from schemas import ConfigSnapshot

    for _, env in node.bus.get(keys.key(state.fleet_name, keys.Q_CONFIG), timeout=1.0):
        if not isinstance(env, str) and isinstance(env.body, ConfigSnapshot):
            zones = env.body.config.get("fleet", {}).get("zones", [])
            with state.lock:
                state.fleet.zones = {z["name"]: z["polygon"] for z in zones}


CONFIG_ASK_S = 5.0  # a robot whose configuration is not known yet is asked this often ...
CONFIG_REFRESH_S = 30.0  # ... and one whose is, this often (it may have been restarted with another)


def ask_configurations(node: Process, state: DashState, asked: dict[str, float]) -> None:
    """Each robot's running configuration from its q/config, for the graph view."""
    from schemas import ConfigSnapshot
    from service.dash.graph_view import graph_of

    now = time.monotonic()
    with state.lock:
        robots = {name: r.graph is not None for name, r in state.robots.items() if name}
    for name, known in robots.items():
        if now - asked.get(name, -1e9) < (CONFIG_REFRESH_S if known else CONFIG_ASK_S):
            continue
        asked[name] = now
        replies = node.bus.get(f"fusewatch/{name}/{keys.Q_CONFIG}", timeout=1.0)
        docs = [env.body.config for _, env in replies if not isinstance(env, str) and isinstance(env.body, ConfigSnapshot)]
        graph = graph_of(docs[0]) if docs else None
        if graph is not None:
            with state.lock:
                state.robot(name).graph = graph


def run_dash(node: Process, port: int, host: str = "127.0.0.1", token: str | None = None,
             fleet: str | None = None) -> None:
    state = DashState(fleet or FLEET_NAME)
    for k in KEYS:
        node.bus.session.declare_subscriber(f"fusewatch/*/{k}", state.on_sample)
    page = resources.files("service.dash").joinpath("index.html").read_bytes()
    fleet_page = resources.files("service.dash").joinpath("fleet.html").read_bytes()
    token = dashboard_token(host, token)
    server = ThreadingHTTPServer((host, port), make_handler(state, page, node.stop, token, fleet_page,
                                                            fleet_history(node, state.fleet_name)))
    server.daemon_threads = True
    thread = threading.Thread(target=server.serve_forever, name="http", daemon=True)
    thread.start()
    suffix = f"?token={token}" if token else ""
    print(f"fusewatch dashboard: http://{host}:{server.server_address[1]}/{'fleet' if fleet else ''}{suffix}", flush=True)
    fused_sub = None
    asked: dict[str, float] = {}  # robot -> when its configuration was last asked for
    try:
        zones_asked = -1e9
        while not node.stop.wait(0.5):
            ask_configurations(node, state, asked)
            if fleet and time.monotonic() - zones_asked > CONFIG_ASK_S:
                zones_asked = time.monotonic()
                ask_fleet_zones(node, state)
            node.info["robots"] = len(state.robots)
            node.info["bad_messages"] = state.bad
            wanted = time.monotonic() - state.fused_wanted < FUSED_IDLE_S
            if wanted and fused_sub is None:
                fused_sub = node.bus.session.declare_subscriber(FUSED, state.on_sample)
            elif not wanted and fused_sub is not None:
                fused_sub.undeclare()
                fused_sub = None
    finally:
        server.shutdown()
