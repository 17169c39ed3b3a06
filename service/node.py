"""What every fusewatch process shares: signals, its Zenoh session, its bus and its health.

A process is a loop ``while not node.stop.is_set()`` over its inputs (see the workers); this
module owns the I/O around that loop.
"""

from __future__ import annotations

import faulthandler
import logging
import os
import signal
import threading
import time
from types import TracebackType

import zenoh

from schemas import Health
from service import keys
from service.bus import Bus, client_config
from service.config import FusewatchConfig
from service.stats import LatencyWindow

logger = logging.getLogger(__name__)


def setup_process(name: str) -> threading.Event:
    """Logging, faulthandler, and SIGINT/SIGTERM turned into a stop event."""
    logging.basicConfig(level=os.environ.get("FUSEWATCH_LOG", "INFO"),
                        format=f"%(asctime)s {name} %(levelname)s %(name)s: %(message)s")
    faulthandler.enable()
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return stop


class Node:
    """A process on the bus that reports its health on ``health/<name>`` at 1 Hz.

    Parameters
    ----------
    name:
        process name (sensor name or worker name).
    cfg:
        the validated configuration.
    connect:
        endpoints to connect to; default: the supervisor's listen endpoints.
    stop:
        event that ends the process; made from signals when not given.
    """

    def __init__(self, name: str, cfg: FusewatchConfig, connect: list[str] | None = None,
                 stop: threading.Event | None = None, session_config: zenoh.Config | None = None) -> None:
        self.name, self.cfg = name, cfg
        self.stop = stop if stop is not None else setup_process(name)
        self._zconf = session_config if session_config is not None else client_config(cfg, connect)
        self.latency = LatencyWindow()
        self.degraded: set[str] = set()
        self.info: dict[str, float | int | str] = {}
        self.started = time.monotonic()
        self.session: zenoh.Session | None = None
        self.bus: Bus
        self._health_thread: threading.Thread | None = None
        self._last_counts: tuple[float, dict[str, int], dict[str, int]] | None = None

    def __enter__(self) -> Node:
        zenoh.init_log_from_env_or("error")
        self.session = zenoh.open(self._zconf)
        self.bus = Bus(self.session, self.cfg.robot, self.name)
        self._health_pub = self.bus.publisher(keys.health(self.name), Health)
        self._health_thread = threading.Thread(target=self._health_loop, name="health", daemon=True)
        self._health_thread.start()
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.stop.set()
        if ev is not None and not isinstance(ev, KeyboardInterrupt):
            self.bus.counters.last_error = f"{type(ev).__name__}: {ev}"
        try:
            self._health_pub.put(self.health(alive=False), time.time_ns())
        except Exception:  # the session may already be gone; nothing to report to
            pass
        if self._health_thread is not None:
            self._health_thread.join(timeout=2)
        self.bus.close()
        if self.session is not None:
            self.session.close()

    def observe(self, stage: str, seconds: float) -> None:
        self.latency.add(stage, seconds * 1000.0)

    def error(self, text: str) -> None:
        self.bus.counters.last_error = text

    def health(self, alive: bool = True) -> Health:
        c = self.bus.counters
        now = time.monotonic()
        with c.lock:
            received, published = dict(c.received), dict(c.published)
            drops, bad, last = dict(c.drops), dict(c.decode_errors), c.last_error
        rin: dict[str, float] = {}
        rout: dict[str, float] = {}
        if self._last_counts is not None:
            t0, r0, p0 = self._last_counts
            dt = max(now - t0, 1e-3)
            rin = {k: (v - r0.get(k, 0)) / dt for k, v in received.items()}
            rout = {k: (v - p0.get(k, 0)) / dt for k, v in published.items()}
        self._last_counts = (now, received, published)
        published.pop(keys.health(self.name), None)
        rout.pop(keys.health(self.name), None)
        status = "stopping" if not alive else ("degraded" if self.degraded else "ok")
        return Health(process=self.name, pid=os.getpid(), alive=alive, uptime_s=now - self.started,
                      status=status, degraded=sorted(self.degraded), rates_in_hz=rin, rates_out_hz=rout,
                      received=received, published=published, drops=drops, decode_errors=bad,
                      latency_ms=self.latency.summary(), info=dict(self.info), last_error=last)

    def _health_loop(self) -> None:
        while not self.stop.wait(1.0):
            try:
                self._health_pub.put(self.health(), time.time_ns())
            except Exception:
                logger.exception("could not publish health")
