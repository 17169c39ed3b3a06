"""`fusewatch run`: every child reports health, a killed child comes back, SIGTERM stops all."""

from __future__ import annotations

import os
import signal
import socket
import time

import pytest

from schemas import Health, decode
from tests.conftest import alive, session, wait_for, write_config

EXPECTED = {"rgbd0", "thermal0", "radar0", "laser0", "fusion", "radar", "detect", "supervisor"}


@pytest.mark.exclusive
def test_run_restarts_a_killed_child_and_stops_everything_on_sigterm(tmp_path, endpoint, spawn) -> None:
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="sup")
    notify = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(notify))
    sock.settimeout(0.1)
    run = spawn("run", "--config", str(cfg), env={"NOTIFY_SOCKET": str(notify), "WATCHDOG_USEC": "2000000"}, name="run")
    latest: dict[str, Health] = {}
    started: dict[int, float] = {}  # pid -> when it started, on our clock: heard, minus its uptime then

    def on_health(sample) -> None:
        h = decode(sample.payload.to_bytes(), Health).body
        latest[h.process] = h
        started.setdefault(h.pid, time.monotonic() - h.uptime_s)

    with session(endpoint) as s:
        s.declare_subscriber("fusewatch/sup/health/*", on_health)
        wait_for(lambda: EXPECTED <= {p for p, h in latest.items() if h.alive}, 60, what=f"health from {EXPECTED}")
        notes = b""
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and (b"READY=1" not in notes or b"WATCHDOG=1" not in notes):
            try:
                notes += sock.recv(4096) + b"\n"
            except TimeoutError:
                pass
        assert b"READY=1" in notes and b"WATCHDOG=1" in notes and b"STATUS=" in notes

        # the simulated sensors share one process, 'sim'; each still reports as itself
        sims = ("rgbd0", "thermal0", "radar0", "laser0")
        victim = latest["thermal0"].pid
        assert {latest[s].pid for s in sims} == {victim} == {latest["supervisor"].info["pid.sim"]}
        assert len({latest[p].pid for p in ("fusion", "radar", "detect", "supervisor")} | {victim}) == 5
        pids = {p: h.pid for p, h in latest.items()}
        os.kill(victim, signal.SIGKILL)
        killed_at = time.monotonic()
        wait_for(lambda: all(latest[s].pid != victim and latest[s].alive for s in sims), 10, what="the sensors restarted")
        # by the new process's own uptime: when it was heard of is up to a health period later
        assert started[latest["thermal0"].pid] - killed_at <= 2.0
        wait_for(lambda: latest["supervisor"].info.get("restarts.sim", 0) >= 1, 3, what="restart counted")
        pids["thermal0"] = latest["thermal0"].pid

        run.popen.send_signal(signal.SIGTERM)
        stopped_at = time.monotonic()
        assert run.popen.wait(timeout=5) == 0
        assert time.monotonic() - stopped_at < 5.0
        wait_for(lambda: not any(alive(pid) for pid in pids.values()), 1.0, what="every child gone")
    sock.close()


@pytest.mark.exclusive
def test_restart_happened_within_two_seconds(tmp_path, endpoint, spawn) -> None:
    """A killed child is running again within 2 s: the new process's own health says when it
    started (its uptime when heard, on the same host's clock), which is after it was spawned."""
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="sup2",
                       extra="[workers.fusion]\nenabled = false\n[workers.radar]\nenabled = false\n"
                             "[workers.detect]\nenabled = false\n[[sensors]]\nname = \"laser0\"\nkind = \"sim_laser\"\n")
    spawn("run", "--config", str(cfg), name="run")
    latest: dict[str, Health] = {}
    heard: dict[int, float] = {}  # pid -> when its first health arrived, minus its uptime then

    def on_health(smp) -> None:
        h = decode(smp.payload.to_bytes(), Health).body
        latest[h.process] = h
        heard.setdefault(h.pid, time.monotonic() - h.uptime_s)

    with session(endpoint) as s:
        s.declare_subscriber("fusewatch/sup2/health/*", on_health)
        wait_for(lambda: "laser0" in latest and "supervisor" in latest, 30, what="laser0 health")
        victim = latest["laser0"].pid
        os.kill(victim, signal.SIGKILL)
        killed = time.monotonic()
        wait_for(lambda: latest["laser0"].pid != victim, 5, what="health from a new laser0")
        started = heard[latest["laser0"].pid]
        assert started - killed <= 2.0, f"running again {started - killed:.2f} s after the kill"
        wait_for(lambda: latest["supervisor"].info.get("pid.laser0") == latest["laser0"].pid, 3,
                 what="the supervisor to report the new pid")
        assert alive(latest["laser0"].pid)
