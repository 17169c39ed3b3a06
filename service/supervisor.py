"""``fusewatch run``: start every configured process, restart the ones that die, stop cleanly.

Each driver and worker runs as its own process (``fusewatch node NAME``), so any of them can
crash, be restarted, or be replaced by a replay without the others noticing. The supervisor's
own Zenoh session is the local hub the children connect to.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from schemas import Header, Health
from service import keys
from service.bus import Bus, supervisor_config
from service.config import FusewatchConfig
from service.node import setup_process
from service.sdnotify import Notifier

logger = logging.getLogger(__name__)

BACKOFF_FIRST_S = 0.2
BACKOFF_CAP_S = 10.0
STABLE_AFTER_S = 30.0  # a process that ran this long starts again from the first back-off
STOP_GRACE_S = 3.5


@dataclass
class MonitoredProcess:
    name: str
    argv: list[str]
    popen: subprocess.Popen[bytes] | None = None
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
    def __init__(self, cfg: FusewatchConfig, config_path: str | None, connect: list[str] | None,
                 child_args: list[str] | None = None) -> None:
        self.cfg, self.config_path, self.connect = cfg, config_path, connect
        self.stop = setup_process("supervisor")
        self.notifier = Notifier()
        self.latest_health: dict[str, tuple[Header, Health]] = {}
        self.started = time.monotonic()
        self._lock = threading.Lock()
        endpoints = local_endpoints(cfg.zenoh.listen)
        base = [sys.executable, "-m", "service.cli", "node"]
        common = ["--robot", cfg.robot] + [a for ep in endpoints for a in ("--connect", ep)] + (child_args or [])
        if config_path:
            common += ["--config", str(Path(config_path).resolve())]
        self.children = [MonitoredProcess(name, base + [name] + common) for name in cfg.processes()]
        self.env = dict(os.environ)
        epoch = cfg.sim.epoch_ns or time.time_ns()
        # Every sim driver renders the same scene; they agree on its time zero through this.
        self.env["FUSEWATCH_SIM_EPOCH_NS"] = str(epoch)

    def _spawn(self, p: MonitoredProcess) -> None:
        p.popen = subprocess.Popen(p.argv, env=self.env)
        p.started = time.monotonic()
        logger.info("started %s (pid %d)", p.name, p.popen.pid)

    def _check(self, p: MonitoredProcess, now: float) -> None:
        if p.popen is None:
            if now >= p.next_start:
                self._spawn(p)
            return
        code = p.popen.poll()
        if code is None:
            return
        p.last_exit = code
        ran = now - p.started
        if ran > STABLE_AFTER_S:
            p.backoff_s = BACKOFF_FIRST_S
        logger.warning("%s exited with %s after %.1f s; restarting in %.1f s", p.name, code, ran, p.backoff_s)
        p.restarts.append(time.time())
        p.next_start = now + p.backoff_s
        p.backoff_s = min(p.backoff_s * 2, BACKOFF_CAP_S)
        p.popen = None

    def _on_health(self, header: Header, body: Health) -> None:
        with self._lock:
            self.latest_health[body.process] = (header, body)

    def own_health(self) -> Health:
        up = sum(1 for p in self.children if p.popen is not None and p.popen.poll() is None)
        info: dict[str, float | int | str] = {"processes": len(self.children), "running": up}
        for p in self.children:
            info[f"restarts.{p.name}"] = len(p.restarts)
            if p.popen is not None:
                info[f"pid.{p.name}"] = p.popen.pid
        degraded = sorted(p.name for p in self.children if p.popen is None or p.popen.poll() is not None)
        return Health(process="supervisor", pid=os.getpid(), uptime_s=time.monotonic() - self.started, status="degraded" if degraded else "ok",
                      degraded=[f"{n}-down" for n in degraded], info=info)

    def run(self) -> int:
        zenoh.init_log_from_env_or("error")
        with zenoh.open(supervisor_config(self.cfg, self.connect)) as session:
            bus = Bus(session, self.cfg.robot, "supervisor")
            health_pub = bus.publisher(keys.health("supervisor"), Health)
            bus.subscribe(keys.health("*"), Health, depth=64)
            config_doc = json.loads(self.cfg.model_dump_json())
            from service.queries import ConfigDoc, serve_config_and_health

            serve_config_and_health(bus, ConfigDoc(config=config_doc), self._health_snapshot)
            # Other robots and tools learn who is up from this token; it vanishes when we do.
            alive = session.liveliness().declare_token(keys.key(self.cfg.robot, "alive"))
            for p in self.children:
                self._spawn(p)
            self.notifier.ready(f"{len(self.children)} processes started")
            logger.info("robot %s: %d processes; zenoh listening on %s", self.cfg.robot, len(self.children),
                        ", ".join(self.cfg.zenoh.listen))
            last_beat = 0.0
            while not self.stop.is_set():
                for ev in bus.events(timeout=0.1):
                    self._on_health(ev.header, ev.body)
                now = time.monotonic()
                for p in self.children:
                    self._check(p, now)
                if now - last_beat >= 1.0:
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
        live = [p.popen for p in self.children if p.popen is not None and p.popen.poll() is None]
        for pop in live:
            try:
                pop.send_signal(signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + STOP_GRACE_S
        for pop in live:
            try:
                pop.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                logger.warning("pid %d did not stop in %.1f s; killing it", pop.pid, STOP_GRACE_S)
                pop.kill()
                pop.wait()
        logger.info("all processes stopped")
