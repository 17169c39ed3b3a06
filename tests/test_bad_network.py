"""A bad network between a robot and the fleet's router: the robot in a network namespace of the
test's own, linked to the router's by a veth pair, through a fault-injecting TCP proxy on the
link (200 ms delay, 5 % of segments held a second, for 10 s), then the link set down for 30 s. A second
robot on a good link beside it. Queries time out cleanly within their timeout, the robot is heard
again within seconds of the link's return, the other robot's people never stop, and the robot
itself never slows (its own people rate, read inside its namespace, as before)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from service.bus import zenoh_config
from tests.conftest import ROOT, free_port, listening, wait_for
from tests.helpers.faulty_link import FaultyLink
from tests.test_fleet import LIGHT

pytestmark = [pytest.mark.exclusive,
              pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None,
                                 reason="network namespaces need root and iproute2's ip")]
QUERY_TIMEOUT_S = 1.0


def sh(*args: str) -> None:
    subprocess.run(args, check=True, capture_output=True, timeout=20)


class Namespace:
    """A network namespace joined to this one by a veth pair: 10.<n>.1 here, 10.<n>.2 there."""

    def __init__(self) -> None:
        n = os.getpid() % 200 + 20
        self.name, self.here_if, self.there_if = f"fw{n}", f"fw{n}h", f"fw{n}n"
        self.here, self.there = f"10.77.{n}.1", f"10.77.{n}.2"
        self.delete()  # what a run killed before its clean-up left
        sh("ip", "netns", "add", self.name)
        sh("ip", "link", "add", self.here_if, "type", "veth", "peer", "name", self.there_if)
        sh("ip", "link", "set", self.there_if, "netns", self.name)
        sh("ip", "addr", "add", f"{self.here}/30", "dev", self.here_if)
        sh("ip", "link", "set", self.here_if, "up")
        sh("ip", "-n", self.name, "addr", "add", f"{self.there}/30", "dev", self.there_if)
        sh("ip", "-n", self.name, "link", "set", self.there_if, "up")
        sh("ip", "-n", self.name, "link", "set", "lo", "up")

    def link(self, up: bool) -> None:
        sh("ip", "link", "set", self.here_if, "up" if up else "down")

    def popen(self, *args: str, log: Path) -> subprocess.Popen[bytes]:
        return subprocess.Popen(["ip", "netns", "exec", self.name, sys.executable, *args], cwd=ROOT,
                                stdout=open(log, "wb"), stderr=subprocess.STDOUT, start_new_session=True)

    def delete(self) -> None:
        subprocess.run(["ip", "netns", "del", self.name], capture_output=True, timeout=20)
        subprocess.run(["ip", "link", "del", self.here_if], capture_output=True, timeout=20)


class Heard:
    """When each robot's people reached a client of the router (monotonic times)."""

    def __init__(self) -> None:
        self.lock, self.times = threading.Lock(), {"ra": [], "rb": []}  # type: ignore[var-annotated]

    def on_people(self, sample: zenoh.Sample) -> None:
        robot = str(sample.key_expr).split("/")[1]
        with self.lock:
            self.times.setdefault(robot, []).append(time.monotonic())

    def since(self, robot: str, t: float) -> list[float]:
        with self.lock:
            return [x for x in self.times[robot] if x >= t]


def _query_took(client: zenoh.Session) -> float:
    t0 = time.monotonic()
    list(client.get("fusewatch/ra/q/people", timeout=QUERY_TIMEOUT_S))
    return time.monotonic() - t0


def _own_rates(log: Path) -> list[int]:
    return [int(x) for x in log.read_text().split() if x.isdigit()]


def test_a_bad_link_costs_the_fleet_that_robots_people_for_a_while_and_the_robot_nothing(tmp_path, spawn) -> None:
    router_port, proxy_port, own = free_port(), free_port(), free_port()
    router = f"tcp/127.0.0.1:{router_port}"
    spawn("router", "--listen", router, name="router")
    listening(router)
    ns = Namespace()
    link = FaultyLink((ns.here, proxy_port), ("127.0.0.1", router_port), delay_s=0.0, hold=0.0)
    procs: list[subprocess.Popen[bytes]] = []
    try:
        (tmp_path / "ra.toml").write_text(LIGHT.format(robot="ra", port=own, x=0.0, y=0.0, yaw=0.0))
        procs.append(ns.popen("-m", "service.cli", "run", "--config", str(tmp_path / "ra.toml"), "--connect",
                              f"tcp/{ns.here}:{proxy_port}", log=tmp_path / "ra.log"))
        procs.append(ns.popen("-m", "tests.helpers.people_rate", f"tcp/127.0.0.1:{own}", "ra", log=tmp_path / "rate.log"))
        (tmp_path / "rb.toml").write_text(LIGHT.format(robot="rb", port=free_port(), x=5.0, y=0.0, yaw=0.0))
        spawn("run", "--config", str(tmp_path / "rb.toml"), "--connect", router, name="rb")
        _phases(router, ns, link, tmp_path)
    finally:
        for p in procs:
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            p.wait(15)
        link.stop()
        ns.delete()


def _phases(router: str, ns: Namespace, link: FaultyLink, tmp_path: Path) -> None:
    heard = Heard()
    with zenoh.open(zenoh_config("client", connect=[router])) as client:
        client.declare_subscriber("fusewatch/*/people", heard.on_people)
        wait_for(lambda: heard.since("ra", 0) and heard.since("rb", 0), 60, what="both robots at the router")
        time.sleep(6)
        baseline = _own_rates(tmp_path / "rate.log")[-5:]
        link.delay_s, link.hold = 0.2, 0.05  # the bad link
        bad_start = time.monotonic()
        took = []
        while time.monotonic() - bad_start < 10:  # ten seconds of it
            took.append(_query_took(client))
        assert max(took) < QUERY_TIMEOUT_S + 0.5, took  # answered or timed out, cleanly
        assert heard.since("ra", bad_start), "nothing of ra through a slow link"
        ns.link(False)
        down = time.monotonic()
        time.sleep(2)
        took = [_query_took(client) for _ in range(10)]
        assert max(took) < QUERY_TIMEOUT_S + 0.5, took
        wait_for(lambda: time.monotonic() - down >= 30, 40, what="30 s of a dead link")
        b_down = heard.since("rb", down)
        assert len(b_down) > 0.8 * 4 * 30, len(b_down)  # rb's 4 Hz never stopped
        during = _own_rates(tmp_path / "rate.log")[-25:]
        link.delay_s, link.hold = 0.0, 0.0
        ns.link(True)
        back = time.monotonic()
        wait_for(lambda: heard.since("ra", back), 20, what="ra heard again after the link's return")
        again_s = heard.since("ra", back)[0] - back
    assert sum(during) / len(during) >= 0.9 * sum(baseline) / len(baseline), (baseline, during)  # never slowed
    assert again_s < 5.0, again_s  # a lost link is tried again every 0.5-2 s (service/bus.py's RETRY)
    print(f"ra heard again {again_s:.1f} s after the link's return; held {link.held} of {link.chunks} chunks")
