"""Real Zenoh sessions between real processes: every message type crosses; bad payloads are counted."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import msgpack
import numpy as np

from schemas import MESSAGES, Header, People, encode
from tests.conftest import ROOT, session


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "tests.helpers.bus_peer", *args], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ))


def _lines_until(proc: subprocess.Popen[str], pred, timeout: float) -> list[dict]:
    out: list[dict] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if line.strip() == "ready":
            continue
        out.append(json.loads(line))
        if pred(out):
            return out
    raise AssertionError(f"subscriber gave {out}; stderr: {proc.stderr.read() if proc.poll() is not None else ''}")


def _ready(proc: subprocess.Popen[str]) -> None:
    assert proc.stdout.readline().strip() == "ready"


def test_publisher_and_subscriber_processes_exchange_every_message_type(endpoint) -> None:
    sub = _start("sub", endpoint, "r1")
    pub = None
    try:
        _ready(sub)
        pub = _start("pub", endpoint, "r1")
        got = _lines_until(sub, lambda out: {o["schema"] for o in out} == set(MESSAGES), timeout=30)
        assert {o["schema"] for o in got} == set(MESSAGES)
        assert all(o["key"].startswith("fusewatch/r1/probe/") for o in got)
    finally:
        for p in (pub, sub):
            if p is not None:
                p.kill()
                p.wait()


def test_a_thousand_malformed_payloads_are_counted_and_the_subscriber_lives_on(endpoint) -> None:
    sub = _start("sub", endpoint, "r2")
    try:
        _ready(sub)
        rng = np.random.default_rng(0)
        good = msgpack.unpackb(encode(People(people=[]), Header(robot="r2")))
        frame = {"schema": "ThermalFrame/1", "header": {},
                 "body": {"counts": {"dtype": "<u2", "shape": [2, 2], "data": b"\0" * 8},
                          "celsius_per_count": 0.01, "celsius_offset": 0.0}}
        bad: list[bytes] = []
        for i in range(1000):
            kind = i % 5
            if kind == 0:
                bad.append(rng.bytes(int(rng.integers(1, 200))))
            elif kind == 1:
                bad.append(msgpack.packb({**good, "schema": f"Bogus/{i}"}))
            elif kind == 2:
                counts = {"dtype": "|O", "shape": [2, 2], "data": b"\0" * 4}
                bad.append(msgpack.packb({**frame, "body": {**frame["body"], "counts": counts}}))
            elif kind == 3:
                counts = {"dtype": "<u2", "shape": [9, 9], "data": b"\0" * 8}
                bad.append(msgpack.packb({**frame, "body": {**frame["body"], "counts": counts}}))
            else:
                bad.append(msgpack.packb(frame)[: -int(rng.integers(1, 10))])
        with session(endpoint) as s:
            pub = s.declare_publisher("fusewatch/r2/probe/junk")
            time.sleep(1.0)  # let the subscription reach us
            for payload in bad:
                pub.put(payload)
                time.sleep(0.0005)
            s.put("fusewatch/r2/probe/People", encode(People(people=[]), Header(robot="r2")))
            time.sleep(0.5)
            s.put("fusewatch/r2/done", encode(People(people=[]), Header(robot="r2")))
            out = _lines_until(sub, lambda o: "decode_errors" in o[-1], timeout=20)
        counters = out[-1]
        assert counters["decode_errors"].get("probe/**") == 1000
        assert "People/1" in counters["seen"]  # the good message after the junk was still taken
        assert sub.wait(timeout=5) == 0
    finally:
        sub.kill()
        sub.wait()
