"""Overload: every simulated sensor at three times its nominal rate for 60 s on this machine.
Memory stays bounded, the people latency a subscriber sees stays bounded, every drop is counted
in health, and nothing dies or is restarted."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from schemas import Health, People, decode
from tests.conftest import session, wait_for, write_config
from tests.test_faults import _pss_mb

TRIPLE = ("[[sensors]]\nname = \"rgbd0\"\nkind = \"sim_rgbd\"\nrate_hz = 90\n"
          "[[sensors]]\nname = \"thermal0\"\nkind = \"sim_thermal\"\nrate_hz = 26\n"
          "[[sensors]]\nname = \"radar0\"\nkind = \"sim_radar\"\nrate_hz = 30\n"
          "[[sensors]]\nname = \"tof0\"\nkind = \"sim_tof\"\nrate_hz = 105\n"
          "[[sensors]]\nname = \"laser0\"\nkind = \"sim_laser\"\nrate_hz = 30\n")
RUN_S = 40.0  # the short version; a soak of hours is a make target's (issue 41)


@pytest.mark.exclusive
def test_three_times_the_sensor_rates_for_forty_seconds(tmp_path, endpoint, spawn) -> None:
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="load", extra=TRIPLE)
    run = spawn("run", "--config", str(cfg), name="run")
    health: dict[str, Health] = {}
    latency: list[tuple[float, float]] = []  # (when, capture -> received s)
    lock = threading.Lock()

    def on_people(s) -> None:
        env = decode(s.payload.to_bytes(), People)
        with lock:
            latency.append((time.monotonic(), (time.time_ns() - env.header.stamp_ns) / 1e9))

    def on_health(s) -> None:
        h = decode(s.payload.to_bytes(), Health).body
        with lock:
            health[h.process] = h

    with session(endpoint) as z:
        z.declare_subscriber("fusewatch/load/people", on_people)
        z.declare_subscriber("fusewatch/load/health/*", on_health)
        wait_for(lambda: len(latency) > 20 and {"detect", "fusion", "radar", "rgbd0"} <= set(health), 90,
                 what="the loaded pipeline's people and health")
        start = time.monotonic()
        pids = {name: h.pid for name, h in health.items()}
        memory: list[tuple[float, float]] = []
        while time.monotonic() - start < RUN_S:
            time.sleep(5.0)
            with lock:
                now_pids = {h.pid for h in health.values()}  # the simulated sensors share one
            memory.append((time.monotonic() - start, sum(_pss_mb(p) for p in now_pids)))
        with lock:
            final = dict(health)
            lat = [(t - start, v) for t, v in latency if t >= start]
    assert run.popen.poll() is None
    assert {name: h.pid for name, h in final.items() if name in pids} == pids  # nothing died or was restarted
    # memory: what it holds after 10-20 s is what it holds at the end (no queue grows)
    early = np.median([m for t, m in memory if 10 <= t <= 20])
    late = np.median([m for t, m in memory if t >= RUN_S - 15])
    assert late <= early + 40, memory
    # latency: bounded, and not growing through the run (a queue that grew would add seconds; the
    # margins are for a shared machine, where other work slows everyone: alone here p99 is 0.05 s)
    first = np.percentile([v for t, v in lat if t < 15], 99)
    last = np.percentile([v for t, v in lat if t >= RUN_S - 15], 99)
    first_median = np.median([v for t, v in lat if t < 15])
    last_median = np.median([v for t, v in lat if t >= RUN_S - 15])
    assert last < 2.0 and last_median <= 3 * first_median + 0.1, (first, last, first_median, last_median)
    assert len([1 for t, _ in lat if t >= RUN_S - 15]) >= 30  # people kept coming
    # what could not be done is counted: frames the workers dropped, ticks the sensors missed
    drops = {f"{name}.{k}": n for name, h in final.items() for k, n in h.drops.items() if n}
    assert drops, {name: h.drops for name, h in final.items()}
    print({"pss_mb": [round(m) for _, m in memory], "p99_s": (round(first, 3), round(last, 3)),
           "median_s": (round(first_median, 3), round(last_median, 3)), "drops": drops})
