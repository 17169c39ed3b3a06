"""``bench fleet``: the fleet's server under 50 robots, through three meshed routers.

Fifty light stand-ins (bench/fleet_standin.py, two processes of 25, one on each of two routers)
publish what robots publish for the fleet, 30 people messages and 30 obstacles messages a second
each with 0-6 people; one of them floods at ten times that. Two whole robots (`fusewatch run` on
the simulated scene, at 10 Hz) are among them. The fleet process (`fusewatch
fleet`) is on the third router, with one hour of a robot's sightings already in its database.
Measured from outside: what reached it of what was sent (its health's counts, by key), what it
shed, its CPU (user + system, /proc/<pid>/stat) and PSS, the sightings written a second, `q/people`
and one hour of `q/history` as a client asks them, each router's CPU, and the bytes a robot costs
(the loopback interface's count: every hop of every link here).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.harness import cpu_s, memory_mb, register_measured
from service.bus import free_port
from service.runtime.children import start_fusewatch

ROBOTS = 50
SECONDS = 30.0
RATE_HZ = 30.0
FLOOD = ROBOTS - 1  # the last robot floods
HOUR_ROBOT = "r999"  # an hour of its sightings is in the database before the run
# Two whole robots among the stand-ins: `fusewatch run` on the simulated scene (RGB-D and thermal
# at 10 Hz, so that two fit on this machine beside everything else), each at its map_pose
FULL = """robot = "{robot}"
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
[[sensors]]
name = "rgbd0"
kind = "sim_rgbd"
rate_hz = 10
[[sensors]]
name = "thermal0"
kind = "sim_thermal"
rate_hz = 8.7
[workers.radar]
enabled = false
[workers.detect]
laser = ""
radar_targets = false
[workers.detect.map_pose]
x_m = {x}
y_m = -30.0
yaw_rad = 1.57
"""
# how many (FUSEWATCH_BENCH_FLEET_FULL): on two cores, two whole robots beside everything else
# saturate the machine, and the fleet's own figures are then the machine's
FULL_ROBOTS = tuple(f"full{k}" for k in range(int(os.environ.get("FUSEWATCH_BENCH_FLEET_FULL", "2"))))
SETTLE_S = 6.0  # the measured window starts this long after the stand-ins do


def _loopback_bytes() -> int:
    """Bytes the loopback interface carried (every link here is on it: robots, routers, fleet)."""
    for line in Path("/proc/net/dev").read_text().splitlines():
        name, _, rest = line.partition(":")
        if name.strip() == "lo":
            return int(rest.split()[0])  # received; on loopback each byte sent is received once
    return 0


def _wait_listening(port: int, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.1)
    raise RuntimeError(f"nothing listens on {port} after {timeout} s")


def _cli(*args: str) -> subprocess.Popen[bytes]:
    return start_fusewatch(*args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _hour_of_sightings(db: Path) -> int:
    from service.fleet.history import History

    h = History(db)
    now = time.time_ns()
    rows = [(now - int(3600e9) + int(k / 30 * 1e9), HOUR_ROBOT, 1 + k % 3, 1, float(k % 17), 2.0, 0.5, 0.0, 36.0)
            for k in range(int(3600 * 30))]
    h.add(rows)
    assert h.flush() is None
    h.close()
    return len(rows)


@register_measured("fleet")
def fleet() -> dict[str, Any]:
    tmp = Path(tempfile.mkdtemp())
    stored = _hour_of_sightings(tmp / "fleet.db")
    ports = [free_port() for _ in range(3)]
    eps = [f"tcp/127.0.0.1:{p}" for p in ports]
    routers = [_cli("router", "--listen", eps[0])]
    _wait_listening(ports[0])
    routers.append(_cli("router", "--listen", eps[1], "--connect", eps[0]))
    routers.append(_cli("router", "--listen", eps[2], "--connect", eps[0], "--connect", eps[1]))
    for p in ports[1:]:
        _wait_listening(p)
    cfg = tmp / "fleet.toml"
    cfg.write_text(f'[zenoh]\nlisten = []\nconnect = ["{eps[0]}"]\n[fleet]\ndatabase = "{tmp / "fleet.db"}"\n')
    fleet_proc = _cli("fleet", "--config", str(cfg), "--connect", eps[0])
    full = []
    for k, name in enumerate(FULL_ROBOTS):
        (tmp / f"{name}.toml").write_text(FULL.format(robot=name, port=free_port(), x=10.0 * k))
        # on the other routers of the mesh than the fleet's: heard across it since the robot's hub
        # is a router when it joins a fleet (docs/PERFORMANCE.md)
        full.append(_cli("run", "--config", str(tmp / f"{name}.toml"), "--connect", eps[1 + k % 2]))
    try:
        return _run(fleet_proc, routers, eps, stored, full)
    finally:
        for p in [*full, fleet_proc, *routers]:
            p.terminate()
        for p in [*full, fleet_proc, *routers]:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def _standins(eps: list[str]) -> list[subprocess.Popen[str]]:
    half = ROBOTS // 2
    return [subprocess.Popen([sys.executable, "-m", "bench.fleet_standin", "--connect", eps[1 + k], "--first",
                              str(k * half), "--count", str(half), "--rate", str(RATE_HZ), "--seconds", str(SECONDS),
                              "--flood", str(FLOOD)], stdout=subprocess.PIPE, text=True) for k in (0, 1)]


def _window(z: Any, fleet_proc: subprocess.Popen[bytes], routers: list[subprocess.Popen[bytes]],
            health: list[Any]) -> dict[str, Any]:
    """The measured window: CPU, bytes, writes and the queries' times while the robots publish."""
    pids = [fleet_proc.pid, *(r.pid for r in routers)]
    cpu0, lo0, t0 = [cpu_s(p) for p in pids], _loopback_bytes(), time.monotonic()
    written0 = int(health[-1].info.get("written", 0))
    q_people, q_history = _ask(z, SECONDS - SETTLE_S - 3.0)
    cpu1, lo1, span = [cpu_s(p) for p in pids], _loopback_bytes(), time.monotonic() - t0
    info = health[-1].info
    return {"fleet_cpu_core_fraction": round((cpu1[0] - cpu0[0]) / span, 3), "fleet_pss_mb": memory_mb([fleet_proc.pid], "Pss"),
            "sightings_written_per_s": round((int(info.get("written", 0)) - written0) / span, 1),
            "q_people_p50_ms": _pct(q_people, 50), "q_people_p99_ms": _pct(q_people, 99), "q_people_asked": len(q_people),
            "q_history_hour_p50_ms": _pct(q_history, 50), "q_history_hour_p99_ms": _pct(q_history, 99),
            "router_cpu_core_fraction": [round((b - a) / span, 3) for a, b in zip(cpu0[1:], cpu1[1:])],
            # every hop counted: robot -> its router -> the fleet's router -> the fleet (and the queries)
            "loopback_bytes_per_robot_per_s": round((lo1 - lo0) / span / ROBOTS),
            # the stand-ins' pairs see the same people (half their tracks), the whole robots their own scenes
            "fleet_people": int(info.get("people", 0)), "standin_tracks": sum((i // 2) % 7 for i in range(ROBOTS)),
            "full_robots_in_view": int(info.get("robots", 0)) - ROBOTS}


def _run(fleet_proc: subprocess.Popen[bytes], routers: list[subprocess.Popen[bytes]], eps: list[str],
         stored: int, full: list[subprocess.Popen[bytes]]) -> dict[str, Any]:
    import zenoh

    from schemas import Health, decode
    from service.bus import zenoh_config

    health: list[Health] = []
    detect: dict[str, Health] = {}  # the whole robots' detect workers: what they published

    def on_detect(s: zenoh.Sample) -> None:
        detect[str(s.key_expr).split("/")[1]] = decode(s.payload.to_bytes(), Health).body

    # a peer, as the fleet process is: a robot's processes are peers that link to the peers they
    # hear of, and a client of the router alone missed the whole robots' health
    with zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"], connect=[eps[0]], multicast=False)) as z:
        z.declare_subscriber("fusewatch/fleet/health/fleet", lambda s: health.append(decode(s.payload.to_bytes(), Health).body))
        z.declare_subscriber("fusewatch/full$*/health/detect", on_detect)
        deadline = time.monotonic() + 60
        while not health and time.monotonic() < deadline:
            time.sleep(0.1)
        if not health:
            raise RuntimeError("no health from the fleet process within 60 s (try `fusewatch fleet` by hand)")
        deadline = time.monotonic() + 90  # the whole robots up and finding people before the crowd comes
        while time.monotonic() < deadline and not (len(detect) == len(full) and
                                                   all(h.published.get("people", 0) for h in detect.values())):
            time.sleep(0.2)
        standins = _standins(eps)
        time.sleep(SETTLE_S)
        window = _window(z, fleet_proc, routers, health)
        sent: dict[str, int] = {}
        for s in standins:
            out, _ = s.communicate(timeout=SECONDS + 30)
            sent.update(json.loads(out.strip().splitlines()[-1])["sent"])
        for p in full:  # their last health says all they published
            p.terminate()
            p.wait(20)
        time.sleep(3.0)  # the last messages in, and counted in a health report
        published = {name: h.published.get("people", 0) + h.published.get("obstacles", 0) for name, h in detect.items()}
        final = health[-1]
    return {"robots": ROBOTS, "rate_hz": RATE_HZ, "seconds": SECONDS, "routers": 3, **_delivery(sent, final, published),
            "full_robots": len(full), "full_robots_published": published, "q_history_stored_rows": stored, **window}


def _delivery(sent: dict[str, int], final: Any, published: dict[str, int]) -> dict[str, Any]:
    """What reached the fleet of what the stand-ins sent (people and obstacles each) and the whole
    robots published, what it shed."""
    flood_sent = sent.pop(f"r{FLOOD:03d}")
    total = 2 * (sum(sent.values()) + flood_sent) + sum(published.values())
    received = final.received.get("people", 0) + final.received.get("obstacles", 0)
    shed = int(final.info.get("shed", 0))
    return {"messages_sent": total, "messages_received": received, "lost": total - received,
            # ... and by each robot's sequence numbers, which says whose (the whole robots' last
            # messages, after their last health report, are in neither count)
            "lost_by_sequence": int(final.info.get("lost", 0)), "losing": final.info.get("losing", ""),
            "ring_drops": dict(final.drops), "shed": shed, "shedding": final.info.get("shedding", ""),
            "flood_sent": 2 * flood_sent, "flood_kept": 2 * flood_sent - shed}


def _ask(z: Any, seconds: float) -> tuple[list[float], list[float]]:
    """`q/people` ten times a second and one hour of one robot's history every two seconds, as
    a client on the fleet's router asks them: the time to the last reply of each."""
    people: list[float] = []
    history: list[float] = []
    stop = time.monotonic() + seconds
    k = 0
    while time.monotonic() < stop:
        t = time.monotonic()
        list(z.get("fusewatch/fleet/q/people", timeout=5.0))
        people.append((time.monotonic() - t) * 1e3)
        if k % 20 == 0:
            t = time.monotonic()
            list(z.get(f"fusewatch/fleet/q/history?since=-3700;robot={HOUR_ROBOT}", timeout=10.0))
            history.append((time.monotonic() - t) * 1e3)
        k += 1
        time.sleep(max(0.0, t + 0.1 - time.monotonic()))
    return people, history


def _pct(xs: list[float], q: float) -> float | None:
    return round(float(np.percentile(xs, q)), 2) if xs else None
