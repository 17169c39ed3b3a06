"""``fusewatch run``: start every configured process, restart the ones that die, stop cleanly.

Each driver and worker runs as its own process (``fusewatch node NAME``), so any of them can
crash, be restarted, or be replaced by a replay without the others noticing. The supervisor's
own Zenoh session is the local hub the children connect to.
"""

from __future__ import annotations

import ctypes
import json
import logging
import multiprocessing
import multiprocessing.context
import os
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path

import zenoh

from schemas import ConfigSnapshot, Header, Health
from service import keys
from service.arguments import Overrides
from service.bus import Bus, supervisor_config
from service.config import FusewatchConfig
from service.errors import ConfigError, FusewatchError
from service.queries import serve_config_and_health
from service.runtime.process import setup_process
from service.runtime.runner import run_process
from service.sdnotify import Notifier

logger = logging.getLogger(__name__)

BACKOFF_FIRST_S = 0.2
BACKOFF_CAP_S = 10.0
STABLE_AFTER_S = 30.0  # a process that ran this long starts again from the first back-off
STOP_GRACE_S = 3.5

PRELOAD = ["service.preload"]  # what the fork server imports once for every child (see there)


def _set_name(name: str) -> None:
    """Name the process (what ps -o comm and top show); forked children share one command line."""
    try:
        ctypes.CDLL(None).prctl(15, f"fw-{name}"[:15].encode(), 0, 0, 0)  # PR_SET_NAME
    except (OSError, AttributeError):
        pass


def child_main(name: str, ov: Overrides, connect: list[str], epoch_ns: int) -> None:
    """What a child process runs: the same as ``fusewatch node NAME``."""
    os.environ["FUSEWATCH_SIM_EPOCH_NS"] = str(epoch_ns)
    _set_name(name)
    try:
        code = run_process(name, ov.load(), connect)
    except ConfigError as exc:
        print("\n".join(exc.problems), file=sys.stderr, flush=True)
        code = 1
    except FusewatchError as exc:
        print(f"fusewatch {name}: {exc}", file=sys.stderr, flush=True)
        code = 1
    sys.exit(code)


@dataclass
class MonitoredProcess:
    name: str
    args: tuple[object, ...]
    proc: multiprocessing.process.BaseProcess | None = None
    started: float = 0.0
    backoff_s: float = BACKOFF_FIRST_S
    next_start: float = 0.0
    restarts: deque[float] = field(default_factory=lambda: deque(maxlen=100))
    last_exit: int | None = None


def local_endpoints(listen: list[str]) -> list[str]:
    """Where a local child reaches the supervisor: a wildcard listen address becomes loopback."""
    out = []
    for ep in listen:
        proto, _, addr = ep.partition("/")
        host, _, port = addr.rpartition(":")
        if host in ("0.0.0.0", "[::]", "", "*"):
            host = "127.0.0.1"
        out.append(f"{proto}/{host}:{port}")
    return out


class Supervisor:
    def __init__(self, cfg: FusewatchConfig, ov: Overrides, connect: list[str] | None) -> None:
        self.cfg, self.connect = cfg, connect
        self.stop = setup_process("supervisor")
        self.notifier = Notifier()
        self.latest_health: dict[str, tuple[Header, Health]] = {}
        self.started = time.monotonic()
        self._lock = threading.Lock()
        endpoints = local_endpoints(cfg.zenoh.listen)
        # children load the same file, with the same overrides, wherever they start
        child_ov = replace(ov, config=str(Path(ov.config).resolve()) if ov.config else None, robot=cfg.robot)
        # Every sim driver renders the same scene; they agree on its time zero through this.
        epoch = cfg.sim.epoch_ns or time.time_ns()
        self.children = [MonitoredProcess(name, (name, child_ov, endpoints, epoch))
                         for name in cfg.processes()]
        # Two malloc arenas are plenty for processes that are a loop and a health thread (glibc
        # would make up to 8 per core). The fork server reads this at start; children inherit it.
        os.environ.setdefault("MALLOC_ARENA_MAX", "2")
        self.ctx = multiprocessing.get_context("forkserver")
        self.ctx.set_forkserver_preload(PRELOAD)

    def _spawn(self, p: MonitoredProcess) -> None:
        p.proc = self.ctx.Process(target=child_main, args=p.args, name=f"fusewatch-{p.name}")
        p.proc.start()
        p.started = time.monotonic()
        logger.info("started %s (pid %d)", p.name, p.proc.pid)

    def _check(self, p: MonitoredProcess, now: float) -> None:
        if p.proc is None:
            if now >= p.next_start:
                self._spawn(p)
            return
        code = p.proc.exitcode
        if code is None:
            return
        p.proc.join(0)  # reap
        p.last_exit = code
        ran = now - p.started
        if ran > STABLE_AFTER_S:
            p.backoff_s = BACKOFF_FIRST_S
        logger.warning("%s exited with %s after %.1f s; restarting in %.1f s", p.name, code, ran, p.backoff_s)
        p.restarts.append(time.time())
        p.next_start = now + p.backoff_s
        p.backoff_s = min(p.backoff_s * 2, BACKOFF_CAP_S)
        p.proc = None

    def _on_health(self, header: Header, body: Health) -> None:
        with self._lock:
            self.latest_health[body.process] = (header, body)

    def own_health(self) -> Health:
        up = sum(1 for p in self.children if p.proc is not None and p.proc.is_alive())
        info: dict[str, float | int | str] = {"processes": len(self.children), "running": up}
        for p in self.children:
            info[f"restarts.{p.name}"] = len(p.restarts)
            if p.last_exit is not None:
                info[f"last_exit.{p.name}"] = p.last_exit
            if p.proc is not None and p.proc.pid is not None:
                info[f"pid.{p.name}"] = p.proc.pid
        degraded = sorted(p.name for p in self.children if p.proc is None or not p.proc.is_alive())
        return Health(process="supervisor", pid=os.getpid(), uptime_s=time.monotonic() - self.started,
                      status="degraded" if degraded else "ok", degraded=[f"{n}-down" for n in degraded], info=info)

    def run(self) -> int:
        zenoh.init_log_from_env_or("error")
        with zenoh.open(supervisor_config(self.cfg, self.connect)) as session:
            bus = Bus(session, self.cfg.robot, "supervisor")
            health_pub = bus.publisher(keys.health("supervisor"), Health)
            bus.subscribe(keys.health("*"), Health, depth=64)
            config_doc = json.loads(self.cfg.model_dump_json())
            serve_config_and_health(bus, ConfigSnapshot(config=config_doc), self._health_snapshot)
            # Other robots and tools learn who is up from this token; it vanishes when we do.
            alive = session.liveliness().declare_token(keys.key(self.cfg.robot, "alive"))
            for p in self.children:
                self._spawn(p)
            self.notifier.ready(f"{len(self.children)} processes started")
            logger.info("robot %s: %d processes; zenoh listening on %s", self.cfg.robot, len(self.children),
                        ", ".join(self.cfg.zenoh.listen))
            last_beat = 0.0
            # systemd wants a ping within WatchdogSec: once a second, or faster if it is short
            beat_s = min(1.0, self.notifier.watchdog_interval_s or 1.0)
            while not self.stop.is_set():
                for ev in bus.events(timeout=0.1):
                    self._on_health(ev.header, ev.body)
                now = time.monotonic()
                for p in self.children:
                    self._check(p, now)
                if now - last_beat >= beat_s:
                    last_beat = now
                    h = self.own_health()
                    health_pub.put(h, time.time_ns())
                    self._on_health(Header(robot=self.cfg.robot, source="supervisor"), h)
                    self.notifier.status(f"{h.info['running']}/{h.info['processes']} processes running")
                    self.notifier.watchdog()
            self.notifier.stopping()
            alive.undeclare()
            self._stop_children()
            bus.close()
        return 0

    def _health_snapshot(self) -> dict[str, tuple[Header, Health]]:
        with self._lock:
            return dict(self.latest_health)

    def _stop_children(self) -> None:
        live = [p.proc for p in self.children if p.proc is not None and p.proc.is_alive()]
        for proc in live:
            proc.terminate()  # SIGTERM: each child sets its stop event and closes its session
        deadline = time.monotonic() + STOP_GRACE_S
        for proc in live:
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                logger.warning("pid %s did not stop in %.1f s; killing it", proc.pid, STOP_GRACE_S)
                proc.kill()
                proc.join()
        logger.info("all processes stopped")
