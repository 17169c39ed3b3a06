"""Opening Zenoh sessions from the configuration, and typed publish/subscribe/get/queryable.

A received payload that does not decode or validate is counted per key and dropped; the process
goes on. Sensor data is received through a small ring per subscription (the newest wins), with
overwrites counted as drops, because a worker that falls behind must skip frames, not queue them.
"""

from __future__ import annotations

import itertools
import json
import logging
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import zenoh

from schemas import Envelope, Header, Message, SchemaError, decode, encode
from schemas.base import FusewatchError
from service import keys
from service.config import FusewatchConfig
from service.config.zenoh import TlsSettings
from service.counters import Counters

logger = logging.getLogger(__name__)

M = TypeVar("M", bound=Message)


RETRY = {"period_init_ms": 500, "period_max_ms": 2000, "period_increase_factor": 2}


def zenoh_config(
    mode: str = "peer",
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    multicast: bool = False,
    tls: TlsSettings | None = None,
    shm_pool_mb: float | None = None,
) -> zenoh.Config:
    """A session's configuration. With ``tls`` (a fleet), the session presents its certificate on
    tls/ links, and a peer does not connect by itself to the routers it hears of: the robot's
    traffic crosses the fleet through its supervisor's one authenticated link, where the fleet
    router's access control sees it. ``shm_pool_mb``: the shared-memory pool large messages go
    through to local readers (ZenohSettings.shm_pool_mb; None: Zenoh's default)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
    if shm_pool_mb is not None:
        shm = "transport/shared_memory/transport_optimization"
        conf.insert_json5(f"{shm}/enabled", json.dumps(shm_pool_mb > 0))
        if shm_pool_mb > 0:
            conf.insert_json5(f"{shm}/pool_size", json.dumps(int(shm_pool_mb * 2**20)))
    if tls is not None:
        conf.insert_json5("transport/link/tls", json.dumps({
            "root_ca_certificate": tls.ca, "connect_certificate": tls.cert, "connect_private_key": tls.key,
            "enable_mtls": True}))
        conf.insert_json5("scouting/gossip/autoconnect", json.dumps({"router": [], "peer": ["peer"]}))
    if listen is not None:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
        # Keep trying: a child may start a moment before the supervisor's listener is up.
        conf.insert_json5("connect/timeout_ms", json.dumps(-1 if mode == "peer" else 10000))
        # A link lost (Wi-Fi, a router's restart) is tried again every 0.5 s doubling to 2 s, not
        # Zenoh's 1 to 4 s: a robot is heard again within about 2 s of its link's return.
        conf.insert_json5("connect/retry", json.dumps(RETRY))
    return conf


def open_session(conf: zenoh.Config, listen: list[str] | None = None) -> zenoh.Session:
    """Open a session; an endpoint another process holds is a one-line error, not a traceback."""
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        if "in use" in str(exc).lower() and listen:
            raise FusewatchError(f"cannot listen on {', '.join(listen)}: in use (another fusewatch run?); "
                                 f"give this one another endpoint, e.g. --listen {_next_port(listen[0])}") from None
        raise FusewatchError(f"cannot open a Zenoh session: {exc}") from None


def split_endpoint(endpoint: str) -> tuple[str, str, str]:
    """``tcp/127.0.0.1:7447`` -> (``tcp``, ``127.0.0.1``, ``7447``)."""
    proto, _, rest = endpoint.partition("/")
    host, _, port = rest.rpartition(":")
    return proto, host, port


def local_endpoint(endpoint: str) -> str:
    """Where a process on this host reaches ``endpoint``: a wildcard listen address becomes loopback."""
    proto, host, port = split_endpoint(endpoint)
    return f"{proto}/{'127.0.0.1' if host in ('0.0.0.0', '[::]', '', '*') else host}:{port}"


def free_port() -> int:
    """A loopback TCP port free now (for a run a tool or a test starts beside it)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def free_endpoint() -> str:
    """A Zenoh endpoint on a free loopback port."""
    return f"tcp/127.0.0.1:{free_port()}"


def _next_port(endpoint: str) -> str:
    proto, host, port = split_endpoint(endpoint)
    return f"{proto}/{host}:{int(port) + 1}" if port.isdigit() else endpoint


def client_config(cfg: FusewatchConfig, connect: list[str] | None = None) -> zenoh.Config:
    """A session for a child process or a tool: a peer that connects to the supervisor.

    It listens on a random loopback port so that the other local peers can reach it directly.
    """
    endpoints = connect or (cfg.zenoh.listen + cfg.zenoh.connect)
    tls = cfg.zenoh.tls
    if tls is not None and any(ep.startswith("tls/") for ep in endpoints):
        # a viewer or tool on the fleet: a client goes only through the router it is given
        return zenoh_config("client", connect=endpoints, multicast=False, tls=tls)
    return zenoh_config("peer", listen=["tcp/127.0.0.1:0"], connect=endpoints, multicast=cfg.zenoh.multicast_scouting,
                        tls=tls, shm_pool_mb=cfg.zenoh.shm_pool_mb)


def supervisor_config(cfg: FusewatchConfig, connect: list[str] | None = None) -> zenoh.Config:
    """The robot's hub. When it joins a fleet (it connects out to a router or another robot, or
    the fleet is TLS) a peer hub becomes a router: it routes for its children, so that the robot
    crosses the fleet on its one link, and a client of the fleet's router (a dashboard, the fleet's
    server) hears the children's people. (As a peer it did not: only peers that reached the
    children directly did.)"""
    out = (connect or []) + cfg.zenoh.connect
    joins = cfg.zenoh.tls is not None or (cfg.zenoh.mode == "peer" and bool(out))
    return zenoh_config(
        "router" if joins else cfg.zenoh.mode,
        listen=cfg.zenoh.listen,
        connect=out,
        multicast=cfg.zenoh.multicast_scouting,
        tls=cfg.zenoh.tls,
        shm_pool_mb=cfg.zenoh.shm_pool_mb,
    )


def congestion(lossless: bool) -> zenoh.CongestionControl:
    """Zenoh's congestion control for a publisher: block (lose nothing) or drop (keep up)."""
    return zenoh.CongestionControl.BLOCK if lossless else zenoh.CongestionControl.DROP


class Publisher(Generic[M]):
    """Publishes one message type on one key, numbering and stamping the headers."""

    def __init__(self, bus: Bus, suffix: str, schema: type[M], express: bool = True, lossless: bool = False) -> None:
        self.bus, self.suffix, self.schema = bus, suffix, schema
        self.key = bus.key(suffix)
        # a live sensor's frame is dropped when the link is congested (the next one is newer);
        # ``lossless`` (a replay as fast as it can go) waits for the link instead
        self._pub = bus.session.declare_publisher(self.key, express=express, congestion_control=congestion(lossless))
        self._seq = itertools.count()

    @property
    def has_subscribers(self) -> bool:
        """Whether anyone subscribes to this key now: a simulator may skip work nobody sees."""
        try:
            # the stub says bool; the wheel returns a MatchingStatus (checked on 1.10)
            status: Any = self._pub.matching_status
            return bool(status.matching)
        except zenoh.ZError:
            return True

    def put(self, body: M, stamp_ns: int, frame_id: str = "", stages: dict[str, int] | None = None) -> Header:
        stages = dict(stages or {})
        stages[self.bus.process] = time.time_ns()
        header = Header(robot=self.bus.robot, source=self.bus.process, frame_id=frame_id,
                        seq=next(self._seq), stamp_ns=stamp_ns, stages=stages)
        self._pub.put(encode(body, header))
        self.bus.counters.sent(self.suffix)
        return header


class Subscription(Generic[M]):
    """A subscription whose callback only stores the raw sample in a bounded ring.

    Decoding happens in the caller's thread (``Bus.events``), never in Zenoh's callback. A
    ``raw`` one (another system's topic: ROS 2) keeps payload and attachment as they came.
    """

    def __init__(self, bus: Bus, keyexpr: str, schema: type[M] | None, depth: int, name: str, raw: bool = False,
                 liveliness: bool = False, skip: str | None = None) -> None:
        self.bus, self.keyexpr, self.schema, self.name, self.raw = bus, keyexpr, schema, name, raw or liveliness
        self.skip = skip  # samples on keys under this prefix are not ours to take (our own, on a wildcard)
        self.ring: deque[tuple[int, str, bytes, bytes | None]] = deque()
        self.depth = depth
        if liveliness:  # tokens that exist now, then each that comes or goes
            self._sub = bus.session.liveliness().declare_subscriber(keyexpr, self._on_token, history=True)
        else:
            self._sub = bus.session.declare_subscriber(keyexpr, self._on_sample)

    def _on_token(self, sample: zenoh.Sample) -> None:
        self._keep(str(sample.key_expr), ALIVE if sample.kind == zenoh.SampleKind.PUT else GONE, None)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if self.skip is not None and key.startswith(self.skip):
            return
        att = sample.attachment.to_bytes() if self.raw and sample.attachment is not None else None
        self._keep(key, sample.payload.to_bytes(), att)

    def _keep(self, key: str, payload: bytes, att: bytes | None) -> None:
        item = (next(self.bus._arrivals), key, payload, att)
        with self.bus._cond:
            if len(self.ring) >= self.depth:
                self.ring.popleft()
                self.bus.counters.drops[self.name] += 1
            self.ring.append(item)
            self.bus.counters.received[self.name] += 1
            self.bus._cond.notify()

    def undeclare(self) -> None:
        self._sub.undeclare()


# a liveliness subscription's samples: the token's key, and one of these as the payload
ALIVE, GONE = b"alive", b"gone"


@dataclass
class RawSample:
    """One sample of a raw subscription: the full key, its payload and attachment."""

    sub: Subscription[Any]
    key: str
    payload: bytes
    attachment: bytes | None


@dataclass
class Event(Generic[M]):
    """One decoded message: which subscription, the full key, the header and the body."""

    sub: Subscription[Any]
    key: str
    header: Header
    body: M


class Bus:
    """One process's Zenoh session with typed helpers. Keys are given as the suffixes of docs/WIRE.md."""

    def __init__(self, session: zenoh.Session, robot: str, process: str) -> None:
        self.session, self.robot, self.process = session, robot, process
        self.counters = Counters()
        self._subs: list[Subscription[Any]] = []
        self._cond = threading.Condition()
        self._arrivals = itertools.count()

    def key(self, suffix: str) -> str:
        return keys.key(self.robot, suffix)

    def publisher(self, suffix: str, schema: type[M], lossless: bool = False) -> Publisher[M]:
        return Publisher(self, suffix, schema, lossless=lossless)

    def subscribe(self, suffix_or_expr: str, schema: type[M] | None = None, depth: int = 2,
                  absolute: bool = False, raw: bool = False, robots: str | None = None,
                  liveliness: bool = False) -> Subscription[M]:
        """Subscribe to a key suffix of this robot, of the ``robots`` (a key expression of robot
        names: ``*``, every robot), or to an absolute key expression. ``raw``: bytes of another
        system's format, handed over undecoded by ``arrivals``; ``liveliness``: the tokens on
        the expression, each arriving as a raw sample with payload ALIVE or GONE."""
        expr = suffix_or_expr if absolute else keys.key(robots, suffix_or_expr) if robots else self.key(suffix_or_expr)
        skip = self.key("") if robots else None  # other robots': our own keys match a wildcard too
        sub = Subscription(self, expr, schema, depth, suffix_or_expr, raw, liveliness, skip)
        self._subs.append(sub)
        return sub

    def events(self, timeout: float) -> Iterator[Event[Any]]:
        """Wait up to ``timeout`` s, then yield every waiting message, oldest arrival first.

        Messages that fail to decode are counted per key and skipped.
        """
        for ev in self.arrivals(timeout):
            if isinstance(ev, Event):
                yield ev

    def arrivals(self, timeout: float) -> Iterator[Event[Any] | RawSample]:
        """As ``events``, with the raw subscriptions' samples among them in their order."""
        with self._cond:
            if not any(s.ring for s in self._subs):
                self._cond.wait(timeout)
            items: list[tuple[int, str, bytes, bytes | None, Subscription[Any]]] = []
            for s in self._subs:
                while s.ring:
                    n, k, p, a = s.ring.popleft()
                    items.append((n, k, p, a, s))
        items.sort(key=lambda it: it[0])
        for _, k, payload, att, s in items:
            if s.raw:
                yield RawSample(s, k, payload, att)
                continue
            try:
                env = decode(payload, s.schema)
            except SchemaError as exc:
                self.counters.bad(s.name, str(exc))
                logger.debug("dropped a bad message on %s: %s", k, exc)
                continue
            yield Event(s, k, env.header, env.body)

    def get(self, selector: str, timeout: float = 2.0, absolute: bool = True) -> list[tuple[str, Envelope[Message] | str]]:
        """Query and collect the replies: (key, envelope) or (key, error text)."""
        expr = selector if absolute else self.key(selector)
        out: list[tuple[str, Envelope[Message] | str]] = []
        for reply in self.session.get(expr, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE):
            if reply.ok is not None:
                k = str(reply.ok.key_expr)
                try:
                    out.append((k, decode(reply.ok.payload.to_bytes())))
                except SchemaError as exc:
                    self.counters.bad(k, str(exc))
                    out.append((k, f"bad reply: {exc}"))
            elif reply.err is not None:
                out.append(("", reply.err.payload.to_string()))
        return out

    def queryable(self, suffix: str,
                  answer: Callable[[str], tuple[Message, Header] | Sequence[tuple[Message, Header]] | None]) -> Any:
        """Serve ``suffix``; ``answer(parameters)`` returns the (message, header) to reply, a list of
        them (one reply each), or None for nothing. A ValueError it raises is the asker's error.

        The answer runs in Zenoh's thread, so it must only read state the process already holds.
        """
        full = self.key(suffix)

        def on_query(query: zenoh.Query) -> None:
            try:
                result = answer(str(query.parameters))
                for body, header in ([result] if isinstance(result, tuple) else result or []):
                    query.reply(full, encode(body, header))
            except ValueError as exc:
                query.reply_err(f"bad query {query.parameters!s}: {exc}")
            except Exception as exc:  # a bad query must never take the process down
                logger.exception("query on %s failed", full)
                query.reply_err(f"{type(exc).__name__}: {exc}")

        q = self.session.declare_queryable(full, on_query)
        return q

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except zenoh.ZError:
                pass
        self._subs.clear()
