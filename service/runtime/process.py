"""A process on the bus: signals, its Zenoh session and typed bus, and its health on
``health/<name>`` at 1 Hz. Workers and drivers get one from the runner; tools open one too."""

from __future__ import annotations

import ctypes
import faulthandler
import logging
import os
import signal
import threading
import time
from collections.abc import Callable
from types import TracebackType

import zenoh

from schemas import Health
from service import keys
from service.bus import Bus, client_config, open_session
from service.config import FusewatchConfig
from service.runtime.health import HealthReport

logger = logging.getLogger(__name__)

# Start-up (imports, caches, the first frames) leaves freed memory in malloc's heap that glibc
# keeps; handing it back a few times early on saves about 13 MB over the default run. Not done
# periodically: trimming while frames come and go made the latency worse.
TRIM_AT_BEATS = (2, 5, 10)


def malloc_trim() -> None:
    try:
        ctypes.CDLL(None).malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


def setup_process(name: str) -> threading.Event:
    """Logging, faulthandler, and SIGINT/SIGTERM turned into a stop event."""
    logging.basicConfig(level=os.environ.get("FUSEWATCH_LOG", "INFO"), force=True,  # a forked child names itself
                        format=f"%(asctime)s {name} %(levelname)s %(name)s: %(message)s")
    faulthandler.enable()
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return stop


class Process:
    """A named session on the bus that reports its health.

    ``health`` builds the Health to publish (``alive`` False on the way out); by default it is
    made from the bus's own counters. ``stop`` ends the process; made from signals when not given.
    ``service``: one of the service's processes (a driver or worker), not a command-line tool.
    """

    def __init__(self, name: str, cfg: FusewatchConfig, connect: list[str] | None = None,
                 stop: threading.Event | None = None, session_config: zenoh.Config | None = None,
                 service: bool = False) -> None:
        self.name, self.cfg, self.service = name, cfg, service
        self.stop = stop if stop is not None else setup_process(name)
        self._zconf = session_config if session_config is not None else client_config(cfg, connect)
        self.health: Callable[[bool], Health] | None = None
        self.info: dict[str, float | int | str] = {}  # what a tool reports in its default health
        self.session: zenoh.Session | None = None
        self._health_thread: threading.Thread | None = None

    def __enter__(self) -> Process:
        # Zenoh logs to stdout, which is a tool's output (query --json): its errors are logged
        # only where stdout is the journal (the service's processes), or when RUST_LOG asks.
        if self.service:
            zenoh.init_log_from_env_or("error")
        else:
            zenoh.try_init_log_from_env()
        self.session = open_session(self._zconf)
        self.bus = Bus(self.session, self.cfg.robot, self.name)
        # dashboards and fleets see processes come and go from these, without polling
        self._alive = self.session.liveliness().declare_token(self.bus.key(keys.alive(self.name)))
        if self.health is None:
            report = HealthReport(self.name, self.bus.counters)
            self.health = lambda alive: report.health(alive, info=self.info)
        self._health_pub = self.bus.publisher(keys.health(self.name), Health)
        self._health_thread = threading.Thread(target=self._health_loop, name="health", daemon=True)
        self._health_thread.start()
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.stop.set()
        if ev is not None and not isinstance(ev, KeyboardInterrupt):
            self.bus.counters.last_error = f"{type(ev).__name__}: {ev}"
        try:
            self._publish_health(alive=False)
        except Exception:  # the session may already be gone; nothing to report to
            pass
        if self._health_thread is not None:
            self._health_thread.join(timeout=2)
        try:
            self._alive.undeclare()
        except zenoh.ZError:
            pass
        self.bus.close()
        if self.session is not None:
            self.session.close()

    def _publish_health(self, alive: bool) -> None:
        assert self.health is not None
        self._health_pub.put(self.health(alive), time.time_ns())

    def _health_loop(self) -> None:
        beat = 0
        while not self.stop.wait(1.0):
            beat += 1
            if beat in TRIM_AT_BEATS:
                malloc_trim()
            try:
                self._publish_health(alive=True)
            except Exception:
                logger.exception("could not publish health")
