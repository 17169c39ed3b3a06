"""A fleet on one machine: three robots and a router; subscribers and queries see them all."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import pytest

from schemas import Obstacles, People, decode
from tests.conftest import ROOT, free_port, listening, session, wait_for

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
y_m = {y}
yaw_rad = {yaw}
"""
POSES = {"alpha": (0.0, 0.0, 0.0), "bravo": (10.0, -2.0, 0.0), "charlie": (20.0, 5.0, math.pi / 2)}


def query(router: str, expr: str, timeout: float = 2.0) -> tuple[list[dict], float]:
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "service.cli", "query", expr, "--connect", router, "--json",
                        "--timeout", str(timeout)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    took = time.monotonic() - t0
    try:
        return [json.loads(x) for x in r.stdout.splitlines() if x.strip()], took
    except json.JSONDecodeError:
        raise AssertionError(f"query printed what is not JSON: {r.stdout[:500]!r} {r.stderr[-500:]!r}") from None


def test_three_robots_through_a_router(tmp_path, spawn) -> None:
    rport = free_port()
    router = f"tcp/127.0.0.1:{rport}"
    spawn("router", "--listen", router, name="router")
    robots = {}
    for name in ("alpha", "bravo", "charlie"):
        cfg = tmp_path / f"{name}.toml"
        x, y, yaw = POSES[name]
        cfg.write_text(LIGHT.format(robot=name, port=free_port(), x=x, y=y, yaw=yaw))
        robots[name] = spawn("run", "--config", str(cfg), "--connect", router, name=name)
    people: dict[tuple[str, int], People] = {}
    obstacles: dict[tuple[str, int], Obstacles] = {}

    def keep(store: dict, schema: type):
        def on_sample(smp) -> None:
            env = decode(smp.payload.to_bytes(), schema)
            store[(str(smp.key_expr).split("/")[1], env.header.stamp_ns)] = env.body
        return on_sample

    def placed() -> set[str]:  # robots with a frame holding someone, seen as people and as obstacles
        return {r for (r, t), p in list(people.items()) if p.people and (r, t) in obstacles}

    with session(router) as s:
        s.declare_subscriber("fusewatch/*/people", keep(people, People))
        s.declare_subscriber("fusewatch/*/obstacles", keep(obstacles, Obstacles))
        try:
            wait_for(lambda: placed() == set(robots), 90, what="people and obstacles from every robot")
        except AssertionError as exc:
            raise AssertionError(f"{exc}; have {sorted(placed())}, people from {sorted({r for r, _ in people})}") from None
    # each person is an obstacle in the fleet's map: the robot's pose applied to the base position
    for (robot, t), ppl in list(people.items()):
        if (robot, t) not in obstacles or not ppl.people:
            continue
        obs = obstacles[(robot, t)]
        assert obs.frame == "map" and obs.robot_pose == pytest.approx(POSES[robot])  # where the robot stands
        x0, y0, yaw = POSES[robot]
        for p in ppl.people:
            if p.position_m is None:
                continue
            o = next(o for o in obs.obstacles if o.id == p.id)
            bx, by = p.position_m[0], p.position_m[1]
            want = (x0 + math.cos(yaw) * bx - math.sin(yaw) * by, y0 + math.sin(yaw) * bx + math.cos(yaw) * by)
            assert math.dist(o.center_m, want) < 1e-6, (robot, o.center_m, want)

    replies, took = query(router, "fusewatch/*/q/people")
    assert sorted(r["robot"] for r in replies if "body" in r) == ["alpha", "bravo", "charlie"]
    assert all(r["schema"] == "People/1" for r in replies if "body" in r)

    robots["charlie"].stop()
    time.sleep(1.0)
    replies, took = query(router, "fusewatch/*/q/people", timeout=2.0)
    assert sorted(r["robot"] for r in replies if "body" in r) == ["alpha", "bravo"]
    assert took < 2.0 + 4.0  # the stopped robot costs at most the timeout (plus process start-up)


def test_a_robot_comes_back_by_itself_when_the_router_restarts(tmp_path, spawn) -> None:
    router = f"tcp/127.0.0.1:{free_port()}"
    first = spawn("router", "--listen", router, name="router")
    cfg = tmp_path / "alpha.toml"
    cfg.write_text(LIGHT.format(robot="alpha", port=free_port(), x=0.0, y=0.0, yaw=0.0))
    robot = spawn("run", "--config", str(cfg), "--connect", router, name="alpha")
    wait_for(lambda: [r for r in query(router, "fusewatch/*/q/people")[0] if "body" in r], 60, what="alpha through the router")

    first.stop()
    replies, took = query(router, "fusewatch/*/q/people", timeout=2.0)
    assert not [r for r in replies if "body" in r] and took < 2.0 + 4.0  # the gap: a clean time-out

    spawn("router", "--listen", router, name="router-again")
    wait_for(lambda: [r for r in query(router, "fusewatch/*/q/people")[0] if "body" in r], 30,
             what="alpha back through the restarted router")
    (health,) = [r for r in query(router, "fusewatch/alpha/q/health")[0] if r.get("body", {}).get("process") == "supervisor"]
    assert all(v == 0 for k, v in health["body"]["info"].items() if k.startswith("restarts."))  # nothing died
    assert robot.popen.poll() is None


def test_a_client_of_the_fleets_router_hears_the_people_of_a_robot_that_connects_to_it(tmp_path, spawn) -> None:
    """A dashboard or the fleet's server in client mode: the robot's hub routes its children's
    people onto its link to the router (as a peer hub it did not: the client heard nothing)."""
    import zenoh

    from service.bus import zenoh_config

    router = f"tcp/127.0.0.1:{free_port()}"
    spawn("router", "--listen", router, name="router")
    listening(router)
    cfg = tmp_path / "alpha.toml"
    cfg.write_text(LIGHT.format(robot="alpha", port=free_port(), x=0.0, y=0.0, yaw=0.0))
    spawn("run", "--config", str(cfg), "--connect", router, name="alpha")
    heard: list[int] = []
    with zenoh.open(zenoh_config("client", connect=[router])) as client:
        client.declare_subscriber("fusewatch/alpha/people", lambda s: heard.append(1))
        wait_for(lambda: len(heard) > 10, 60, what="alpha's people at a client of the router")
        replies = [r for r in client.get("fusewatch/alpha/q/people", timeout=5) if r.ok]
    assert replies, "alpha's q/people unanswered through the router"


@pytest.mark.exclusive
def test_ten_robots_across_two_meshed_routers_answer_one_query_within_a_second(spawn) -> None:
    """Each robot here is the process that answers its people queries (the detect worker, alone);
    five join each router, the routers join each other, and a client on one router asks all."""
    from service.bus import zenoh_config

    a, b = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    spawn("router", "--listen", a, name="router-a")
    spawn("router", "--listen", b, "--connect", a, name="router-b")
    robots = [f"r{i}" for i in range(10)]
    for i, robot in enumerate(robots):
        spawn("node", "detect", "--robot", robot, "--connect", a if i % 2 == 0 else b, name=robot)
    import zenoh

    listening(a)  # a client opened before the router listens gives up after its connect timeout

    with zenoh.open(zenoh_config("client", connect=[a])) as z:
        def alive() -> int:
            return sum(1 for r in z.liveliness().get("fusewatch/*/alive/detect", timeout=1.0) if r.ok)

        def ask() -> set[str]:
            got = set()
            for reply in z.get("fusewatch/*/q/people", timeout=1.0):
                if reply.ok:
                    got.add(str(reply.ok.key_expr).split("/")[1])
                    if len(got) == len(robots):
                        break
            return got

        wait_for(lambda: alive() == 10, 120, step=0.5, what="ten robots' liveliness tokens through the mesh")
        # a process is alive from its session's start; its queryable comes once its step is built
        # (a busy machine starting ten of them: seconds later)
        wait_for(lambda: ask() == set(robots), 120, step=0.5, what="ten robots' people queryables through the mesh")
        times, answered = [], []
        for _ in range(3):
            t0 = time.monotonic()
            answered.append(ask())
            times.append(time.monotonic() - t0)
    assert all(got == set(robots) for got in answered), answered
    assert max(times) < 1.0, times
