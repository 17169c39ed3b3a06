"""Shared fixtures: free ports, configs written to temp dirs, fusewatch subprocesses, a test bus."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from service.bus import free_endpoint, free_port  # noqa: F401  (free_port: the tests' import)

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
MODEL = SHARED / "models" / "yolox_nano.onnx"


def local_endpoint() -> str:
    """A Zenoh endpoint on a free loopback port."""
    return free_endpoint()


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "exclusive: measures rates or timing of real processes, so needs the "
                                       "machine to itself: `make test` runs the rest two at a time, then these alone")


@pytest.fixture
def endpoint() -> str:
    return local_endpoint()


def write_config(path: Path, endpoint: str, robot: str = "t1", extra: str = "") -> Path:
    path.write_text(f'robot = "{robot}"\n[zenoh]\nlisten = ["{endpoint}"]\n{extra}\n')
    return path


class Proc:
    """A fusewatch subprocess in its own process group, stopped at teardown."""

    def __init__(self, args: list[str], env: dict[str, str] | None = None, log: Path | None = None) -> None:
        self.log = log
        out = open(log, "wb") if log else subprocess.DEVNULL
        self.popen = subprocess.Popen([sys.executable, "-m", "service.cli", *args], cwd=ROOT, stdout=out,
                                      stderr=subprocess.STDOUT, start_new_session=True,
                                      env={**os.environ, **(env or {})})

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> int | None:
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait()
        return self.popen.returncode

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log and self.log.exists() else ""


@pytest.fixture
def spawn(tmp_path: Path) -> Iterator[Callable[..., Proc]]:
    procs: list[Proc] = []

    def start(*args: str, env: dict[str, str] | None = None, name: str = "proc") -> Proc:
        p = Proc(list(args), env, tmp_path / f"{name}-{len(procs)}.log")
        procs.append(p)
        return p

    yield start
    for p in procs:
        p.stop(signal.SIGKILL if p.popen.poll() is None else signal.SIGTERM)


def session(endpoint: str) -> zenoh.Session:
    from service.bus import zenoh_config

    return zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"], connect=[endpoint]))


def wait_for(pred: Callable[[], object], timeout: float, step: float = 0.05, what: str = "condition") -> object:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout:.1f} s waiting for {what}")


def listening(endpoint: str, timeout: float = 60.0) -> None:
    """Wait until a process listens on ENDPOINT (``tcp/`` or ``tls/``, host:port): a client opened
    before a router is up fails after its connect timeout, which a busy machine can outlast."""
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)

    def accepts() -> bool:
        try:
            with socket.create_connection((host, int(port)), timeout=0.5):
                return True
        except OSError:
            return False

    wait_for(accepts, timeout, step=0.1, what=f"a listener on {endpoint}")


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, not reaped yet, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie still answers kill(0); look at its state
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[-1][0] != "Z"
    except FileNotFoundError:
        return False


def requires_model() -> pytest.MarkDecorator:
    return pytest.mark.skipif(not MODEL.is_file(), reason=f"reference model not found at {MODEL}")


@pytest.fixture
def ros_router() -> Iterator[str]:
    """A router as a ROS 2 machine's rmw_zenohd (tests/helpers/ros_graph.py) on a free port."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    p = subprocess.Popen([sys.executable, "-m", "tests.helpers.ros_graph", "router", endpoint], cwd=ROOT,
                         stdout=subprocess.PIPE, start_new_session=True)
    listening(endpoint)
    yield endpoint
    p.terminate()
    p.wait(10)
