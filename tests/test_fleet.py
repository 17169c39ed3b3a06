"""A fleet on one machine: three robots and a router; subscribers and queries see them all."""

from __future__ import annotations

import json
import subprocess
import sys
import time

from schemas import Obstacles, People, decode
from tests.conftest import ROOT, free_port, session, wait_for

LIGHT = """robot = "{robot}"
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
[[sensors]]
name = "rgbd0"
kind = "sim_rgbd"
rate_hz = 4
[[sensors]]
name = "thermal0"
kind = "sim_thermal"
rate_hz = 4
[workers.radar]
enabled = false
[workers.detect]
laser = ""
radar_targets = false
min_hits = 1
[workers.detect.map_pose]
x_m = {x}
"""


def query(router: str, expr: str, timeout: float = 2.0) -> tuple[list[dict], float]:
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "service.cli", "query", expr, "--connect", router, "--json",
                        "--timeout", str(timeout)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    took = time.monotonic() - t0
    return [json.loads(x) for x in r.stdout.splitlines() if x.strip()], took


def test_three_robots_through_a_router(tmp_path, spawn) -> None:
    rport = free_port()
    router = f"tcp/127.0.0.1:{rport}"
    spawn("router", "--listen", router, name="router")
    robots = {}
    for i, name in enumerate(("alpha", "bravo", "charlie")):
        cfg = tmp_path / f"{name}.toml"
        cfg.write_text(LIGHT.format(robot=name, port=free_port(), x=10.0 * i))
        robots[name] = spawn("run", "--config", str(cfg), "--connect", router, name=name)
    seen: dict[str, int] = {}
    frames: dict[str, str] = {}
    with session(router) as s:
        s.declare_subscriber("fusewatch/*/people", lambda smp: seen.__setitem__(
            str(smp.key_expr).split("/")[1], len(decode(smp.payload.to_bytes(), People).body.people)))
        s.declare_subscriber("fusewatch/*/obstacles", lambda smp: frames.__setitem__(
            str(smp.key_expr).split("/")[1], decode(smp.payload.to_bytes(), Obstacles).body.frame))
        wait_for(lambda: set(seen) == set(robots), 90, what=f"people from every robot (have {sorted(seen)})")
        wait_for(lambda: set(frames) == set(robots), 10, what="obstacles from every robot")
        assert set(frames.values()) == {"map"}

    replies, took = query(router, "fusewatch/*/q/people")
    assert sorted(r["robot"] for r in replies if "body" in r) == ["alpha", "bravo", "charlie"]
    assert all(r["schema"] == "People/1" for r in replies if "body" in r)

    robots["charlie"].stop()
    time.sleep(1.0)
    replies, took = query(router, "fusewatch/*/q/people", timeout=2.0)
    assert sorted(r["robot"] for r in replies if "body" in r) == ["alpha", "bravo"]
    assert took < 2.0 + 4.0  # the stopped robot costs at most the timeout (plus process start-up)
