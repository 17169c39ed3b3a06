"""Faults survived by real processes: a flood of malformed payloads on every key the service reads,
malformed query parameters on every queryable; and `fusewatch doctor` on a broken installation."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import msgpack
import pytest

from schemas import Health, People, SchemaError, decode
from service.bus import Bus
from tests.conftest import ROOT, session, wait_for, write_config

LIGHT = ("[workers.radar]\nenabled = false\n[workers.detect]\nradar_targets = false\nmin_hits = 1\n"
         "[[sensors]]\nname = \"rgbd0\"\nkind = \"sim_rgbd\"\nrate_hz = 5\n"
         "[[sensors]]\nname = \"thermal0\"\nkind = \"sim_thermal\"\nrate_hz = 5\n"
         "[[sensors]]\nname = \"laser0\"\nkind = \"sim_laser\"\n")
READ_KEYS = ["raw/rgbd/rgbd0", "raw/thermal/thermal0", "fused/rgbd0", "raw/laser/laser0", "health/detect"]
PER_KEY = 2000  # 10,000 in all


def _pss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
        if line.startswith("Pss:"):
            return int(line.split()[1]) / 1024
    return 0.0


def _garbage(i: int) -> bytes:
    """Payloads that are not messages, in every way we could think of."""
    kinds = [
        b"\x00\xff" * (i % 50),  # not msgpack
        msgpack.packb([1, 2, 3]),  # msgpack, not a map
        msgpack.packb({"schema": "NoSuch/9", "header": {}, "body": {}}),  # unknown schema
        msgpack.packb({"schema": "FusedFrame/1", "header": {"stamp_ns": -5}, "body": {"color": 3}}),  # bad fields
        msgpack.packb({"schema": "RGBDFrame/1", "header": {}, "body": {  # an array claiming more bytes than sent
            "color": {"dtype": "|u1", "shape": [100000, 100000, 3], "data": b"\0"},
            "depth": {"dtype": "<u2", "shape": [1, 1], "data": b"\0\0"}, "intrinsics": {"fx": 1, "fy": 1, "cx": 0, "cy": 0}}}),
        msgpack.packb({"schema": "LaserScan/1", "header": {}, "body": {"ranges_m": {"dtype": "|O", "shape": [1], "data": b"x"}}}),
    ]
    return kinds[i % len(kinds)]


def test_a_flood_of_malformed_payloads_and_queries_kills_nothing(tmp_path, endpoint, spawn) -> None:
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="flood", extra=LIGHT)
    spawn("run", "--config", str(cfg), name="run")
    latest: dict[str, Health] = {}
    people: list[People] = []
    stamps: set[int] = set()  # every people message's capture stamp, as the subscriber got them

    def on_health(smp) -> None:
        try:
            h = decode(smp.payload.to_bytes(), Health).body
        except SchemaError:  # our own garbage on health/detect
            return
        latest[h.process] = h

    with session(endpoint) as s:
        s.declare_subscriber("fusewatch/flood/health/*", on_health)
        def on_people(smp) -> None:
            env = decode(smp.payload.to_bytes(), People)
            people.append(env.body)
            stamps.add(env.header.stamp_ns)

        s.declare_subscriber("fusewatch/flood/people", on_people)
        wait_for(lambda: {"fusion", "detect", "supervisor"} <= set(latest) and people, 60, what="the service up")
        # memory is compared with the steady state's, not the first frame's: a fresh clone on a busy
        # machine measured fusion at 61 MB on its first frames and 94 MB after the flood, where an
        # older venv measures 86 -> 88 MB
        people.clear()
        wait_for(lambda: len(people) >= 60, 60, what="sixty frames of people")
        pids = {name: h.pid for name, h in latest.items()}
        before = {name: _pss_mb(pid) for name, pid in pids.items() if name in ("fusion", "detect")}
        pubs = {k: s.declare_publisher(f"fusewatch/flood/{k}") for k in READ_KEYS}
        for i in range(PER_KEY):
            for pub in pubs.values():
                pub.put(_garbage(i))
            if i % 200 == 0:
                time.sleep(0.01)  # let the rings turn over, as a real flood would arrive over time
        bus = Bus(s, "flood", "test")
        for params in ("since=abc", "limit=-1", "limit=0", "since=-10s;until=soon", "x" * 1_000_000, "limit=99999999"):
            for q in ("q/people/history", "q/people", "q/health", "q/config", "q/calibration"):
                bus.get(f"fusewatch/flood/{q}?{params}", timeout=2)
        (_, bad), = bus.get("fusewatch/flood/q/people/history?since=abc", timeout=3)
        assert isinstance(bad, str) and "bad query" in bad
        seen = set(stamps)
        history = bus.get("fusewatch/flood/q/people/history?limit=99999999", timeout=3)
        # a limit past the cap answers all it holds (every message the subscriber got: fewer than
        # the cap of 2000 here, so the cap itself is tested on the history alone, in test_detect)
        held = {env.header.stamp_ns for _, env in history if not isinstance(env, str)}
        assert len(history) <= 2000 and seen <= held, (len(history), len(seen), len(seen - held))
        people.clear()
        wait_for(lambda: len(people) >= 5, 20, what="people still published after the flood")
        time.sleep(2.0)
        now = {name: h.pid for name, h in latest.items()}
        assert all(now[name] == pid for name, pid in pids.items()), (pids, now)  # nobody died or restarted
        for name in ("fusion", "detect"):
            assert _pss_mb(pids[name]) < before[name] + 30, (name, before[name], _pss_mb(pids[name]))
        # every payload arrived and was counted: refused as it was decoded, or overwritten in its ring
        for name, key in (("fusion", "raw/rgbd/rgbd0"), ("fusion", "raw/thermal/thermal0"), ("detect", "fused/rgbd0"),
                          ("detect", "raw/laser/laser0")):
            h = latest[name]
            assert h.received[key] >= PER_KEY, (name, key, h.received)
            assert h.decode_errors.get(key, 0) >= 20, (name, key, h.decode_errors)  # some decoded and refused (how many: timing)
            assert h.decode_errors.get(key, 0) + h.drops.get(key, 0) >= 0.9 * PER_KEY, (name, key, h.decode_errors, h.drops)


def test_doctor_says_what_is_wrong_and_how_to_fix_it(tmp_path) -> None:
    cfg = tmp_path / "robot.toml"
    cfg.write_text('robot = "doc"\n[zenoh]\nlisten = ["tcp/127.0.0.1:1"]\nconnect = ["tcp/127.0.0.1:9"]\n'
                   '[workers.fusion]\ncalibration = "/nowhere/calibration.json"\n'
                   '[workers.radar]\nradar = "ti0"\n[workers.detect]\nlaser = ""\n'
                   '[[sensors]]\nname = "rgbd0"\nkind = "sim_rgbd"\n[[sensors]]\nname = "thermal0"\nkind = "sim_thermal"\n'
                   '[[sensors]]\nname = "ti0"\nkind = "ti_mmwave"\ncli_port = "/dev/nothere0"\ndata_port = "/dev/nothere1"\n')
    r = subprocess.run([sys.executable, "-m", "service.cli", "doctor", "--config", str(cfg), "--recordings", str(tmp_path)],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    out = r.stdout
    assert "warn  /dev/nothere0: (cli_port): no such device (sensor ti0); the driver waits for it" in out
    assert "fix: plug it in" in out
    assert "FAIL  /nowhere/calibration.json: (file): no such file" in out and "fusewatch calibrate thermal" in out
    assert "FAIL  tcp/127.0.0.1:9 does not answer" in out
    assert f"ok    {tmp_path}:" in out and "GB free for recordings" in out
    good = subprocess.run([sys.executable, "-m", "service.cli", "doctor", "--recordings", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert good.returncode == 0, good.stdout


@pytest.mark.exclusive
def test_a_stalled_subscriber_does_not_slow_the_pipeline(tmp_path, endpoint, spawn) -> None:
    """A dashboard that stops reading (its callback blocks) must cost the robot nothing."""
    extra = LIGHT.replace("rate_hz = 5", "rate_hz = 10", 1)
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="slow", extra=extra)
    spawn("run", "--config", str(cfg), name="run")
    arrivals: list[float] = []
    with session(endpoint) as s, session(endpoint) as stalled:
        s.declare_subscriber("fusewatch/slow/people", lambda _smp: arrivals.append(time.monotonic()))
        wait_for(lambda: len(arrivals) > 20, 60, what="people flowing")

        def rate() -> float:
            t = time.monotonic()
            recent = [a for a in arrivals if t - a < 5.0]
            return len(recent) / 5.0

        time.sleep(5.0)
        before = rate()
        # 1.5 MB fused frames and raw frames, taken by a reader that sleeps a second on each
        for key in ("fusewatch/slow/fused/**", "fusewatch/slow/raw/**", "fusewatch/slow/people"):
            stalled.declare_subscriber(key, lambda _smp: time.sleep(1.0))
        time.sleep(8.0)
        after = rate()
    assert before >= 8.0 and after >= 0.85 * before, (before, after)
