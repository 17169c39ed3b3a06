"""``fusewatch run``: start every configured process, restart the ones that die, stop cleanly.

Each driver and worker runs as its own process (``fusewatch node NAME``), so any of them can
crash, be restarted, or be replaced by a replay without the others noticing; only the simulated
sensors share one, 'sim' (``sim.one_process``). The supervisor's own Zenoh session is the local
hub the children connect to.
"""

from __future__ import annotations

import ctypes
import json
import logging
import os
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import zenoh

from schemas import ConfigSnapshot, Header, Health
from service import keys
from service.arguments import Overrides
from service.bus import Bus, local_endpoint, open_session, supervisor_config
from service.config import FusewatchConfig
from service.errors import EXIT_CANNOT_START, ConfigError, FusewatchError
from service.placement import pin, placement
from service.queries import serve_config_and_health
from service.restart_policy import Child, RestartPolicy
from service.runtime.children import process_state, tool_gone
from service.runtime.process import malloc_trim, setup_process
from service.runtime.runner import run_process
from service.sdnotify import Notifier
from service.zygote import ForkedChild, Zygote

logger = logging.getLogger(__name__)

STOP_GRACE_S = 3.5
# The supervisor is the robot's Zenoh hub: every frame passes through its session, and glibc keeps
# what the frames' buffers freed in steps of its heap and arenas (an 8-minute watch of its private
# pages: +420 KB, and +180 KB trimmed every 30 s). A trim holds each arena for a moment the
# routing threads may wait on, twice a minute; the workers, whose frames are large, do not trim
# after start-up (TRIM_AT_BEATS). The soak's p99 latency says what it costs.
TRIM_EVERY_S = 30.0

M_ARENA_MAX = -8  # mallopt(3)


def _mallopt(param: int, value: int) -> None:
    try:
        ctypes.CDLL(None).mallopt(param, value)
    except (OSError, AttributeError):  # not glibc
        pass


def _set_name(name: str) -> None:
    """Name the process (what ps -o comm and top show); forked children share one command line."""
    try:
        ctypes.CDLL(None).prctl(15, f"fw-{name}"[:15].encode(), 0, 0, 0)  # PR_SET_NAME
    except (OSError, AttributeError):
        pass


def child_main(name: str, ov: Overrides, connect: list[str], epoch_ns: int, cpus: list[int] | None) -> None:
    """What a child process runs: the same as ``fusewatch node NAME``, on its CPUs."""
    os.environ["FUSEWATCH_SIM_EPOCH_NS"] = str(epoch_ns)
    _set_name(name)
    pin(cpus)
    try:
        code = run_process(name, ov.load(), connect)
    except ConfigError as exc:
        print("\n".join(exc.problems), file=sys.stderr, flush=True)
        code = EXIT_CANNOT_START
    except FusewatchError as exc:
        print(f"fusewatch {name}: {exc}", file=sys.stderr, flush=True)
        code = EXIT_CANNOT_START
    sys.exit(code)


def _trouble(c: Child) -> str:
    return "failed" if c.state == "failed" else "crashloop" if c.crashloop else "down"


class Supervisor:
    def __init__(self, cfg: FusewatchConfig, ov: Overrides, connect: list[str] | None) -> None:
        self.cfg, self.connect = cfg, connect
        self.stop = setup_process("supervisor")
        self.notifier = Notifier()
        self.latest_health: dict[str, tuple[Header, Health]] = {}
        self.started = time.monotonic()
        self._lock = threading.Lock()
        endpoints = [local_endpoint(ep) for ep in cfg.zenoh.listen]  # where the children reach it
        # children load the same file, with the same overrides, wherever they start
        child_ov = replace(ov, config=str(Path(ov.config).resolve()) if ov.config else None, robot=cfg.robot)
        # Every sim driver renders the same scene; they agree on its time zero through this.
        epoch = cfg.sim.epoch_ns or time.time_ns()
        groups = cfg.process_groups()  # each child runs one process, or the simulated sensors together
        self.cpus = placement(cfg)
        pin(self.cpus.get("supervisor"))
        self.args = {name: (name, child_ov, endpoints, epoch, self.cpus.get(name)) for name in groups}
        required = set(cfg.supervisor.required)
        self.children = [Child(name, required=bool(required & {name, *members})) for name, members in groups.items()]
        # health comes from each process by its own name, also from one that shares a child
        self.child_of = {m: c for c in self.children for m in groups[c.name]}
        self.procs: dict[str, ForkedChild] = {}
        self.policy = RestartPolicy(cfg.supervisor)
        self.exit_code = 0
        # Two malloc arenas are plenty for processes that are a loop and a few threads (glibc
        # would make up to 8 per core); set before the fork, every child has it.
        _mallopt(M_ARENA_MAX, 2)
        import service.preload  # noqa: F401  # what every child shares with us (see there)

        self.zygote = Zygote(child_main)  # before our Zenoh session: children are forked from it

    def _spawn(self, c: Child, now: float) -> None:
        proc = self.zygote.spawn(self.args[c.name])
        self.procs[c.name] = proc
        self.policy.started(c, proc.pid, now)
        logger.info("started %s (pid %d)", c.name, proc.pid)

    def _check(self, c: Child, now: float) -> None:
        if self.policy.due(c, now):
            self._spawn(c, now)
            return
        proc = self.procs.get(c.name)
        if proc is None or c.state != "running":
            return
        code = proc.exitcode
        if code is None:
            if self.policy.stopped(c, process_state(proc.pid) == "T", now):  # T: SIGSTOP (t, a debugger's, is not)
                logger.error("%s (pid %s) is stopped by a signal (SIGSTOP): killing it", c.name, proc.pid)
                proc.kill()
                c.stopped_since = None
                c.last_heard = now
            elif self.policy.stalled(c, now):
                quiet = now - (c.last_heard if c.last_heard is not None else c.started)
                logger.error("%s (pid %s) has not reported health for %.1f s: stopped responding; killing it",
                             c.name, proc.pid, quiet)
                proc.kill()  # its exit is handled on a later pass, as any other
                c.last_heard = now  # one kill: not again while the kernel takes it down
            return
        del self.procs[c.name]
        state = self.policy.exited(c, code, now)
        (logger.error if state == "failed" else logger.warning)("%s: %s", c.name, c.why)
        if state == "failed" and c.required:
            logger.error("%s is required: stopping everything (exit 1) for systemd to restart the service", c.name)
            self.exit_code = 1
            self.stop.set()

    def _on_health(self, header: Header, body: Health) -> None:
        with self._lock:
            self.latest_health[body.process] = (header, body)
        child = self.child_of.get(body.process)
        if child is not None and body.alive:
            self.policy.heard(child, body.pid, time.monotonic())

    def own_health(self) -> Health:
        running = [c for c in self.children if c.state == "running"]
        info: dict[str, float | int | str] = {"processes": len(self.children), "running": len(running)}
        for c in self.children:
            info[f"restarts.{c.name}"] = c.restarts_total
            info[f"state.{c.name}"] = c.state
            if c.last_exit is not None:
                info[f"last_exit.{c.name}"] = c.last_exit
            if c.pid is not None:
                info[f"pid.{c.name}"] = c.pid
            if c.name in self.cpus:
                info[f"cpus.{c.name}"] = ",".join(map(str, self.cpus[c.name]))
            if c.state == "waiting":
                info[f"next_start_s.{c.name}"] = round(max(c.next_start - time.monotonic(), 0.0), 1)
            info[f"crashloop.{c.name}"] = int(c.crashloop)
        degraded = sorted(f"{c.name}-{_trouble(c)}" for c in self.children if c.state in ("waiting", "failed"))
        last = next((f"{c.name}: {c.why}" for c in self.children if c.state == "failed"),
                    next((f"{c.name}: {c.why}" for c in self.children if c.crashloop), None))
        return Health(process="supervisor", pid=os.getpid(), uptime_s=time.monotonic() - self.started,
                      status="degraded" if degraded else "ok", degraded=degraded, info=info, last_error=last)

    def run(self) -> int:
        zenoh.init_log_from_env_or("error")
        with open_session(supervisor_config(self.cfg, self.connect), self.cfg.zenoh.listen) as session:
            bus = Bus(session, self.cfg.robot, "supervisor")
            health_pub = bus.publisher(keys.health("supervisor"), Health)
            bus.subscribe(keys.health("*"), Health, depth=64)
            config_doc = json.loads(self.cfg.model_dump_json())
            serve_config_and_health(bus, ConfigSnapshot(config=config_doc), self._health_snapshot)
            # Other robots and tools learn who is up from this token; it vanishes when we do.
            alive = session.liveliness().declare_token(keys.key(self.cfg.robot, keys.alive("supervisor")))
            now = time.monotonic()
            for c in self.children:
                self._spawn(c, now)
            self.notifier.ready(f"{len(self.children)} processes started")
            logger.info("robot %s: %d processes; zenoh listening on %s", self.cfg.robot, len(self.children),
                        ", ".join(self.cfg.zenoh.listen))
            last_beat = last_trim = 0.0
            # systemd wants a ping within WatchdogSec: once a second, or faster if it is short
            beat_s = min(1.0, self.notifier.watchdog_interval_s or 1.0)
            while not self.stop.is_set():
                for ev in bus.events(timeout=0.1):
                    self._on_health(ev.header, ev.body)
                if not self.zygote.alive():
                    # no child could be started again, nor its exit seen: systemd starts us afresh
                    logger.error("the zygote (pid %d) the children are forked from is gone: stopping everything "
                                 "(exit 1) for systemd to restart the service", self.zygote.pid)
                    self.exit_code = 1
                    break
                if tool_gone():
                    logger.warning("the tool that started the service is gone: stopping everything")
                    break
                now = time.monotonic()
                for c in self.children:
                    self._check(c, now)
                if now - last_beat >= beat_s:
                    last_beat = now
                    h = self.own_health()
                    health_pub.put(h, time.time_ns())
                    self._on_health(Header(robot=self.cfg.robot, source="supervisor"), h)
                    self.notifier.status(f"{h.info['running']}/{h.info['processes']} processes running")
                    self.notifier.watchdog()
                if now - last_trim >= TRIM_EVERY_S:
                    last_trim = now
                    malloc_trim()
            self.notifier.stopping()
            alive.undeclare()
            self._stop_children()
            bus.close()
        return self.exit_code

    def _health_snapshot(self) -> dict[str, tuple[Header, Health]]:
        with self._lock:
            return dict(self.latest_health)

    def _stop_children(self) -> None:
        live = [p for p in self.procs.values() if p.is_alive()]
        for proc in live:
            proc.terminate()  # SIGTERM: each child sets its stop event and closes its session
        deadline = time.monotonic() + STOP_GRACE_S
        for proc in live:
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                logger.warning("pid %s did not stop in %.1f s; killing it", proc.pid, STOP_GRACE_S)
                proc.kill()
                proc.join()
        self.zygote.close()
        logger.info("all processes stopped")
