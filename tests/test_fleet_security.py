"""A TLS fleet on loopback: a robot with its certificate works end to end through the router; a
robot's valid certificate cannot publish or answer under another robot; a viewer cannot publish;
a client with no certificate gets nothing. The robot has ROS 2 on (its ROS process on the ROS
router of its own machine): that keeps working, and none of it reaches the fleet. Zenoh denies
silently, so the tests watch what arrives."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import zenoh

from schemas import Header, People, Person, decode, encode
from service.ros2 import types, wire
from tests.conftest import ROOT, free_port, listening, wait_for
from tests.helpers.ros_graph import ros_node_config
from tests.test_fleet import LIGHT

TLS = """[zenoh.tls]
ca = "{certs}/ca.crt"
cert = "{certs}/alpha.crt"
key = "{certs}/alpha.key"
"""


def client(certs: Path, name: str | None, endpoint: str) -> zenoh.Config:
    """A fleet client as a test would be one: through the router only, with NAME's certificate."""
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    c.insert_json5("connect/timeout_ms", "3000")
    tls: dict[str, object] = {"root_ca_certificate": str(certs / "ca.crt"), "enable_mtls": True}
    if name:
        tls.update(connect_certificate=str(certs / f"{name}.crt"), connect_private_key=str(certs / f"{name}.key"))
    c.insert_json5("transport/link/tls", json.dumps(tls))
    return c


def fake(pid: int) -> bytes:
    return encode(People(people=[Person(id=pid, stamp_ns=1, bbox=(0, 0, 1, 1), confidence=1.0)]), Header(robot="alpha"))


ROS2 = """[ros2]
enabled = true
router = ["{router}"]
"""


def test_a_tls_fleet_lets_each_robot_speak_only_for_itself(tmp_path, spawn, ros_router) -> None:
    certs = tmp_path / "fleet"
    for args in (["init"], ["issue", "router"], ["issue", "alpha"], ["issue", "bravo"], ["issue", "dash"]):
        subprocess.run([sys.executable, "-m", "service.cli", "certs", *args, "--dir", str(certs)], cwd=ROOT, check=True,
                       capture_output=True, timeout=60)
    router = f"tls/127.0.0.1:{free_port()}"
    spawn("router", "--listen", router, "--tls", str(certs), "--robot", "alpha", "--robot", "bravo", "--viewer", "dash",
          name="router")
    listening(router)
    cfg = tmp_path / "alpha.toml"
    cfg.write_text(LIGHT.format(robot="alpha", port=free_port(), x=0.0, y=0.0, yaw=0.0) + TLS.format(certs=certs)
                   + ROS2.format(router=ros_router))
    spawn("run", "--config", str(cfg), "--connect", router, name="alpha")
    ros_side: list[int] = []  # the detections of each Detection3DArray a ROS node receives
    ros = zenoh.open(ros_node_config(ros_router))
    ros.declare_subscriber(f"0/alpha/people/{wire.dds_type_name(types.DETECTIONS)}/*", lambda smp: ros_side.append(
        len(types.from_cdr(smp.payload.to_bytes(), types.DETECTIONS).detections)))

    zenoh.init_log_from_env_or("error")
    seen: list[tuple[str, int]] = []  # (key, person id) of every People the viewer receives
    with zenoh.open(client(certs, "dash", router)) as dash:
        def on_people(smp: zenoh.Sample) -> None:
            body = decode(smp.payload.to_bytes(), People).body
            seen.extend((str(smp.key_expr), p.id) for p in body.people)
            seen.append((str(smp.key_expr), -1))  # a message, whoever is in it

        dash.declare_subscriber("fusewatch/*/people", on_people)
        leaked: list[str] = []  # ROS keys are the robot's own graph's, not the fleet's
        dash.declare_subscriber("0/**", lambda smp: leaked.append(str(smp.key_expr)))

        def answers() -> list[str]:
            return [str(r.ok.key_expr) for r in dash.get("fusewatch/*/q/people", timeout=2) if r.ok]

        # the robot, with its certificate, works end to end: its people arrive, its queryable answers
        wait_for(lambda: any(k == "fusewatch/alpha/people" for k, _ in seen), 90, what="alpha's people at the viewer")
        assert answers() == ["fusewatch/alpha/q/people"]
        wait_for(lambda: len(ros_side) >= 5 and any(ros_side), 30, what="alpha's people as Detection3DArray on ROS")
        ros.close()

        with zenoh.open(client(certs, "bravo", router)) as bravo, zenoh.open(client(certs, "dash", router)) as dash2:
            bravo.declare_queryable("fusewatch/alpha/q/people", lambda q: q.reply("fusewatch/alpha/q/people", fake(666)))
            time.sleep(1.0)
            for _ in range(5):
                bravo.put("fusewatch/alpha/people", fake(666))  # bravo speaking for alpha: dropped
                bravo.put("fusewatch/bravo/people", fake(777))  # for itself: delivered
                dash2.put("fusewatch/alpha/people", fake(888))  # a viewer publishes nothing
                time.sleep(0.1)
            wait_for(lambda: ("fusewatch/bravo/people", 777) in seen, 10, what="bravo's own people")
            replies = [decode(r.ok.payload.to_bytes()).body for r in dash.get("fusewatch/alpha/q/people", timeout=2)
                       if r.ok]
            assert replies and all(all(p.id != 666 for p in b.people) for b in replies)  # only alpha answers
        time.sleep(0.5)
        assert not [s for s in seen if s[1] in (666, 888)], seen
        assert leaked == []

    try:  # a client with no certificate gets nothing, or no session at all
        stranger = zenoh.open(client(certs, None, router))
    except zenoh.ZError:
        return
    with stranger:
        got: list[str] = []
        stranger.declare_subscriber("fusewatch/**", lambda smp: got.append(str(smp.key_expr)))
        time.sleep(1.5)
        assert got == [] and [r for r in stranger.get("fusewatch/*/q/people", timeout=1) if r.ok] == []


FLEET_TLS = """[zenoh]
listen = []
[zenoh.tls]
ca = "{certs}/ca.crt"
cert = "{certs}/fleet.crt"
key = "{certs}/fleet.key"
[fleet]
database = "{db}"
"""


def test_the_fleet_server_has_its_own_certificate_and_only_it_speaks_for_the_fleet(tmp_path, spawn) -> None:
    """`fusewatch fleet` with its own certificate (`router --fleet fleet`) reads a robot and
    publishes the fleet's people; a robot that writes under fusewatch/fleet/ is not heard."""
    from schemas import FleetPeople, Obstacle, Obstacles

    certs = tmp_path / "fleet"
    for args in (["init"], ["issue", "router"], ["issue", "alpha"], ["issue", "fleet"], ["issue", "dash"]):
        subprocess.run([sys.executable, "-m", "service.cli", "certs", *args, "--dir", str(certs)], cwd=ROOT, check=True,
                       capture_output=True, timeout=60)
    router = f"tls/127.0.0.1:{free_port()}"
    spawn("router", "--listen", router, "--tls", str(certs), "--robot", "alpha", "--fleet", "fleet", "--viewer", "dash",
          name="router")
    listening(router)
    cfg = tmp_path / "fleet.toml"
    cfg.write_text(FLEET_TLS.format(certs=certs, db=tmp_path / "fleet.db"))
    spawn("fleet", "--config", str(cfg), "--connect", router, name="fleet")
    zenoh.init_log_from_env_or("error")
    views: list[FleetPeople] = []
    with zenoh.open(client(certs, "alpha", router)) as alpha, zenoh.open(client(certs, "dash", router)) as dash:
        dash.declare_subscriber("fusewatch/fleet/people", lambda s: views.append(decode(s.payload.to_bytes(), FleetPeople).body))
        token = alpha.liveliness().declare_token("fusewatch/alpha/alive/supervisor")
        forged = encode(FleetPeople(people=[], robots=[], zones={"forged": 1}), Header(robot="fleet"))

        def seen_alpha() -> bool:
            now = time.time_ns()
            header = Header(robot="alpha", source="detect", stamp_ns=now)
            alpha.put("fusewatch/alpha/people", encode(People(people=[Person(id=5, stamp_ns=now, bbox=None, confidence=0.8)]),
                                                       header))
            alpha.put("fusewatch/alpha/obstacles", encode(Obstacles(frame="map", obstacles=[
                Obstacle(id=5, center_m=(1.0, 2.0), radius_m=0.5)]), header))
            alpha.put("fusewatch/fleet/people", forged)  # alpha speaking for the fleet: dropped
            return any(v.people and v.people[0].seen_by[0].robot == "alpha" for v in views)

        wait_for(seen_alpha, 60, step=0.1, what="alpha's person in the fleet's view, through the TLS router")
        assert all(v.zones != {"forged": 1} for v in views)
        token.undeclare()
