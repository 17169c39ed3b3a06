"""``make chaos`` (``python -m bench.chaos [--seconds 600] [--seed 1] [--every 5,20]``): the default rig on
the simulated scene for ten minutes, its laser a SICK LMS emulated on a pseudo-terminal, and every
5-20 s (seeded) one fault: a random child SIGKILLed or SIGSTOPped, the router it reports to killed
and started again, the laser unplugged and plugged back 1-4 s later, or a burst of malformed
payloads on the keys the workers read. Measured from outside, by a subscriber on the robot's own endpoint
(what a planner on the robot sees) and one through the router (what the fleet sees): the share of
seconds with a people message, the worst gap, every process the supervisor gave up on (it should
give up on none: a crash loop is retried), and, after a SIGTERM at the end, every process of the
service gone. One JSON line (docs/REPORT.md); the tests run a short version."""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from schemas import Health, decode
from service import keys
from service.bus import free_endpoint, zenoh_config
from service.runtime.children import descendants, process_state, start_fusewatch

ROBOT = "chaos"
FAULTS = ("sigkill", "sigstop", "router", "unplug", "garbage")
# the default rig, its laser a SICK LMS on a pseudo-terminal (the emulator scans the same scene)
CONFIG = """robot = "{robot}"
[sim]
epoch_ns = {epoch}
[[sensors]]
name = "rgbd0"
kind = "sim_rgbd"
[[sensors]]
name = "thermal0"
kind = "sim_thermal"
[[sensors]]
name = "radar0"
kind = "sim_radar"
[[sensors]]
name = "laser0"
kind = "sick_lms"
port = "{port}"
baud = 500000
"""
GARBAGE_KEYS = (keys.raw("rgbd", "rgbd0"), keys.raw("thermal", "thermal0"), keys.fused("rgbd0"), keys.RADAR_TARGETS)


@dataclass
class Seen:
    """What the outside subscribers saw, by the monotonic clock."""

    local: list[float] = field(default_factory=list)
    fleet: list[float] = field(default_factory=list)
    supervisor: Health | None = None
    gave_up: set[str] = field(default_factory=set)
    crashloops: set[str] = field(default_factory=set)
    laser_unplugged: bool = True  # the laser driver's health says its scanner is gone (till first seen) ...
    laser_unplugs_said: int = 0  # ... and how many times it began to, once it had been there
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_health(self, sample: Any) -> None:
        try:
            h = decode(sample.payload.to_bytes(), Health).body
        except Exception:  # noqa: BLE001 - not ours to judge here: the service counts its own
            return
        if h.process == "laser0":
            gone = "scanner-unplugged" in h.degraded
            with self.lock:
                self.laser_unplugs_said += gone and not self.laser_unplugged
                self.laser_unplugged = gone
        if h.process != "supervisor":
            return
        with self.lock:
            self.supervisor = h
            self.gave_up |= {d.rsplit("-", 1)[0] for d in h.degraded if d.endswith("-failed")}
            self.crashloops |= {d.rsplit("-", 1)[0] for d in h.degraded if d.endswith("-crashloop")}

    def children(self) -> dict[str, int]:
        with self.lock:
            info = self.supervisor.info if self.supervisor else {}
        return {k.split(".", 1)[1]: int(v) for k, v in info.items() if k.startswith("pid.")}


def coverage(times: list[float], start: float, end: float) -> tuple[float, float]:
    """(share of whole seconds in [start, end) with a message, the longest gap between messages)."""
    seconds = int(end - start)
    if seconds <= 0:
        return 0.0, 0.0
    hit = {int(t - start) for t in times if start <= t < end}
    inside = sorted(t for t in times if start <= t < end)
    gaps = [b - a for a, b in zip([start, *inside], [*inside, end])]
    return len(hit & set(range(seconds))) / seconds, max(gaps)


def emulated_laser(folder: Path, epoch_ns: int) -> Any:
    """A SICK LMS (180°, 0.5°) on a pseudo-terminal in ``folder``, scanning the simulated scene."""
    import numpy as np

    from drivers.sick.emulator import SickEmulator
    from drivers.sim.frames import laser_scan
    from drivers.sim.scene import build_scene
    from service.config import SimScene

    scene, rng = build_scene(SimScene()), np.random.default_rng(0)
    angles = np.radians(np.arange(-90, 90.01, 0.5))
    return SickEmulator(folder / "lms", lambda: laser_scan(scene, (time.time_ns() - epoch_ns) / 1e9, rng, angles=angles))


class Chaos:
    def __init__(self, seed: int, folder: Path) -> None:
        self.rng = random.Random(seed)
        self.router_ep, self.robot_ep = free_endpoint(), free_endpoint()
        epoch = time.time_ns()
        self.laser = emulated_laser(folder, epoch)
        cfg = folder / "chaos.toml"
        cfg.write_text(CONFIG.format(robot=ROBOT, epoch=epoch, port=folder / "lms"))
        self.router = start_fusewatch("router", "--listen", self.router_ep, stdout=sys.stderr)
        self.service = start_fusewatch("run", "--config", str(cfg), "--listen", self.robot_ep, "--connect",
                                       self.router_ep, stdout=sys.stderr, stderr=sys.stderr)
        self.events: list[dict[str, Any]] = []
        self.router_down_s = 0.0

    def fault(self, kind: str, seen: Seen, session: zenoh.Session, t: float) -> None:
        children = seen.children()
        if kind in ("sigkill", "sigstop") and children:
            name = self.rng.choice(sorted(children))
            os.kill(children[name], signal.SIGKILL if kind == "sigkill" else signal.SIGSTOP)
            self.events.append({"t": round(t, 1), "fault": kind, "process": name})
        elif kind == "router":
            down = time.monotonic()
            self.router.kill()
            self.router.wait()
            time.sleep(self.rng.uniform(0.5, 3.0))
            self.router = start_fusewatch("router", "--listen", self.router_ep, stdout=sys.stderr)
            self.router_down_s += time.monotonic() - down
            self.events.append({"t": round(t, 1), "fault": kind})
        elif kind == "unplug":
            self.laser.disconnect()
            time.sleep(self.rng.uniform(1.0, 4.0))
            self.laser.reconnect()
            self.events.append({"t": round(t, 1), "fault": kind, "process": "laser0"})
        elif kind == "garbage":
            for _ in range(200):
                key = keys.key(ROBOT, self.rng.choice(GARBAGE_KEYS))
                session.put(key, self.rng.randbytes(self.rng.randint(0, 4000)))
            self.events.append({"t": round(t, 1), "fault": kind})

    def stop(self) -> dict[str, Any]:
        """SIGTERM, as systemd stops the unit: how long it took, and what was left running."""
        tree = descendants(self.service.pid)
        t0 = time.monotonic()
        self.service.send_signal(signal.SIGTERM)
        try:
            code: int | None = self.service.wait(15)
        except Exception:  # noqa: BLE001 - a timeout: said below as what was left
            code = None
        took = time.monotonic() - t0
        time.sleep(0.5)
        left = [p for p in tree if process_state(p) not in (None, "Z")]
        for p in left:
            os.kill(p, signal.SIGKILL)
        self.router.kill()
        self.laser.close()
        return {"exit": code, "stop_s": round(took, 2), "left_running": len(left)}


def _sessions(c: Chaos, seen: Seen) -> tuple[zenoh.Session, zenoh.Session]:
    local = zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"], connect=[c.robot_ep]))
    fleet = zenoh.open(zenoh_config("client", connect=[c.router_ep]))
    people = keys.key(ROBOT, keys.PEOPLE)
    local.declare_subscriber(people, lambda s: seen.local.append(time.monotonic()))
    fleet.declare_subscriber(people, lambda s: seen.fleet.append(time.monotonic()))
    local.declare_subscriber(keys.key(ROBOT, keys.health("*")), seen.on_health)
    return local, fleet


def run(seconds: float, seed: int, every_s: tuple[float, float] = (5.0, 20.0)) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="fusewatch-chaos-") as tmp:
        return _run(seconds, seed, every_s, Chaos(seed, Path(tmp)))


def _run(seconds: float, seed: int, every_s: tuple[float, float], c: Chaos) -> dict[str, Any]:
    seen = Seen()
    time.sleep(1.0)  # the router first: the sessions below connect to it
    local, fleet = _sessions(c, seen)
    try:
        deadline = time.monotonic() + 90
        while not (seen.local and seen.children()) and time.monotonic() < deadline:
            time.sleep(0.2)
        start = time.monotonic()
        next_at = start + c.rng.uniform(*every_s)
        while time.monotonic() < start + seconds:
            if time.monotonic() >= next_at:
                c.fault(c.rng.choice(FAULTS), seen, local, time.monotonic() - start)
                next_at = time.monotonic() + c.rng.uniform(*every_s)
            time.sleep(0.1)
        end = time.monotonic()
        stopped = c.stop()
    finally:
        local.close()
        fleet.close()
    return _result(seconds, seed, seen, c, (start, end), stopped)


def _result(seconds: float, seed: int, seen: Seen, c: Chaos, span: tuple[float, float],
            stopped: dict[str, Any]) -> dict[str, Any]:
    share, gap = coverage(seen.local, *span)
    fleet_share, fleet_gap = coverage(seen.fleet, *span)
    kinds = {k: sum(1 for e in c.events if e["fault"] == k) for k in FAULTS}
    info = seen.supervisor.info if seen.supervisor else {}
    restarts = {k.split(".", 1)[1]: v for k, v in info.items() if k.startswith("restarts.")}
    return {"bench": "chaos", "seconds": seconds, "seed": seed, "faults": len(c.events), "by_kind": kinds,
            "people_seconds_share": round(share, 4), "worst_gap_s": round(gap, 2),
            "fleet_people_seconds_share": round(fleet_share, 4), "fleet_worst_gap_s": round(fleet_gap, 2),
            "router_down_s": round(c.router_down_s, 1), "gave_up": sorted(seen.gave_up),
            "crashloops": sorted(seen.crashloops), "restarts": restarts, "laser_unplugs_said": seen.laser_unplugs_said,
            "laser_back_at_end": not seen.laser_unplugged, **stopped, "events": c.events}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.chaos", description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=600.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--every", default="5,20", help="seconds between faults, drawn between these two (5,20)")
    p.add_argument("--out", help="also write the JSON line here (make chaos: docs/report/chaos.json)")
    args = p.parse_args(argv)
    lo, hi = (float(v) for v in args.every.split(","))
    out = run(args.seconds, args.seed, (lo, hi))
    print(json.dumps(out))
    if args.out:
        Path(args.out).write_text(json.dumps(out) + "\n")
    ok = out["people_seconds_share"] >= 0.97 and not out["gave_up"] and out["left_running"] == 0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
