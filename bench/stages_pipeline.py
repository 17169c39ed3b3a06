"""The whole pipeline, live: capture to `people` published, at 30 Hz RGB-D, 8.7 Hz thermal, 20 Hz radar.

Starts ``fusewatch run`` on the default simulated scene (every process on this machine's cores,
simulators included), listens to ``people`` for a while, and reports the latency from each
frame's capture stamp to its arrival, the rate, the frames the detector skipped, and the memory
of every process.
"""

from __future__ import annotations

import os
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from bench.harness import cpu_s, memory_mb, register_measured
from service.runtime.children import start_fusewatch

DURATION_S = float(os.environ.get("FUSEWATCH_BENCH_PIPELINE_S", "20"))
# TOML added to the run's configuration, to measure a setting beside the default (the placements
# in service/placement.py were compared so: FUSEWATCH_BENCH_EXTRA='[supervisor]\ncpus = "off"')
EXTRA_CONFIG = os.environ.get("FUSEWATCH_BENCH_EXTRA", "")


def _start_service() -> tuple[subprocess.Popen[bytes], str]:
    """``fusewatch run`` on the default simulated scene, on a free loopback port."""
    from service.bus import free_endpoint

    ep = free_endpoint()
    cfg = Path(tempfile.mkdtemp()) / "bench.toml"
    cfg.write_text(f'robot = "bench"\n[zenoh]\nlisten = ["{ep}"]\n' + EXTRA_CONFIG)
    model = os.environ.get("FUSEWATCH_BENCH_MODEL")  # `fusewatch bench pipeline --model M.onnx`
    proc = start_fusewatch("run", "--config", str(cfg), *(["--model", model] if model else []),
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return proc, ep


def _memory(health: dict, service_pid: int) -> dict:
    """Memory of every process of the service, as the kernel counts it."""
    pids = [h.pid for h in health.values()]
    # the zygote the children are forked from holds its share of their common pages
    parents = {int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1]) for pid in pids
               if Path(f"/proc/{pid}/stat").exists()}
    pids = sorted(set(pids) | (parents - {os.getpid(), service_pid}) | {service_pid})
    rss, pss = memory_mb(pids, "Rss"), memory_mb(pids, "Pss")
    names: dict[int, list[str]] = {}  # the simulated sensors share one process
    for name, h in sorted(health.items()):
        names.setdefault(h.pid, []).append(name)
    by_process = {"+".join(ns): memory_mb([pid], "Pss") for pid, ns in names.items()}
    by_process["zygote"] = round(pss - sum(by_process.values()), 1)
    return {"rss_total_mb": rss, "pss_total_mb": pss, "pss_by_process_mb": by_process, "processes": len(pids)}


@register_measured("pipeline")
def pipeline() -> dict:
    import zenoh

    from schemas import Health, People, decode
    from service.bus import zenoh_config

    proc, ep = _start_service()
    lat: list[float] = []
    from_driver: list[float] = []
    gaps: dict[str, list[float]] = {}
    health: dict[str, Health] = {}
    lock = threading.Lock()
    measuring = threading.Event()

    def on_people(sample) -> None:
        now = time.time_ns()
        env = decode(sample.payload.to_bytes(), People)
        if measuring.is_set():
            with lock:
                lat.append((now - env.header.stamp_ns) / 1e6)
                # from the moment the RGB-D driver handed the frame over (the simulator's
                # rendering, which a real camera does not do, is not part of the pipeline)
                if "rgbd0" in env.header.stages:
                    from_driver.append((now - env.header.stages["rgbd0"]) / 1e6)
                # where the time goes: capture -> each process that passed it on -> this subscriber
                marks = [("capture", env.header.stamp_ns), *sorted(env.header.stages.items(), key=lambda kv: kv[1]),
                         ("subscriber", now)]
                for (a, ta), (b, tb) in zip(marks, marks[1:]):
                    gaps.setdefault(f"{a}->{b}", []).append((tb - ta) / 1e6)

    def on_health(sample) -> None:
        h = decode(sample.payload.to_bytes(), Health).body
        health[h.process] = h

    try:
        with zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"], connect=[ep])) as z:
            z.declare_subscriber("fusewatch/bench/people", on_people)
            z.declare_subscriber("fusewatch/bench/health/*", on_health)
            time.sleep(12)  # start-up: imports, first frames, tracks
            start_health = {k: v.model_copy() for k, v in health.items()}
            cpu = _window(measuring, _pids(start_health, proc.pid))
            end = dict(health)
            memory = _memory(end, proc.pid)
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(10)
    return {**_summary(lat, from_driver, gaps, start_health, end, memory), **cpu, **_stages(end)}


def _window(measuring: threading.Event, pids: dict[int, str]) -> dict:
    """DURATION_S of measuring, and each process's CPU over it."""
    cpu0, t0 = _cpu(pids), time.monotonic()
    measuring.set()
    time.sleep(DURATION_S)
    measuring.clear()
    return _core_percent(pids, cpu0, _cpu(pids), time.monotonic() - t0)


def _pids(health: dict, service_pid: int) -> dict[int, str]:
    """Every process of the service by pid, named by what runs in it (the simulated sensors share one)."""
    names: dict[int, list[str]] = {service_pid: []}
    for name, h in sorted(health.items()):
        names.setdefault(h.pid, []).append(name)
    return {pid: "+".join(ns) or "supervisor" for pid, ns in names.items()}


def _cpu(pids: dict[int, str]) -> dict[int, float]:
    out = {}
    for pid in pids:
        try:
            out[pid] = cpu_s(pid)
        except OSError:  # gone (restarted): not counted
            pass
    return out


def _core_percent(pids: dict[int, str], before: dict[int, float], after: dict[int, float], span_s: float) -> dict:
    """Each process's CPU over the window as a per cent of one core, and the service's beyond
    the simulated sensors (which a robot does not run)."""
    from service.config import FusewatchConfig

    by = {pids[p]: round(100 * (after[p] - before[p]) / span_s, 1) for p in before if p in after}
    sensors = {s.name for s in FusewatchConfig().sensors}
    sim = sum(v for k, v in by.items() if set(k.split("+")) <= sensors)
    return {"core_percent_by_process": by, "core_percent_total": round(sum(by.values()), 1),
            "core_percent_beyond_sim": round(sum(by.values()) - sim, 1), "core_percent_beyond_sim_target": 30.0}


def _stages(health: dict) -> dict:
    """Where a worker's time goes: each stage it times (p50 ms, from its health)."""
    return {"stage_p50_ms": {name: {k: round(v.p50_ms, 3) for k, v in h.latency_ms.items()}
                             for name, h in sorted(health.items()) if h.latency_ms}}


def _summary(lat: list[float], from_driver: list[float], gaps: dict[str, list[float]],
             start_health: dict, end: dict, memory: dict) -> dict:
    """The figures of one measured window: latency from capture and from the driver, where the
    time went, the detector's skipped frames (health at the window's ends) and memory."""
    a = np.asarray(lat)
    b = np.asarray(from_driver)
    det0, det1 = start_health.get("detect"), end.get("detect")
    received = lambda h: h.received.get("fused/rgbd0", 0) if h else 0  # noqa: E731
    dropped = lambda h: h.drops.get("fused/rgbd0", 0) if h else 0  # noqa: E731
    rgbd = end.get("rgbd0")
    return {
        "p50_ms": round(float(np.percentile(a, 50)), 2) if a.size else None,
        "p99_ms": round(float(np.percentile(a, 99)), 2) if a.size else None,
        "latency_cdf_ms": [round(float(np.percentile(a, q)), 2) for q in range(0, 101, 5)] if a.size else [],
        "per_s": round(a.size / DURATION_S, 1),
        "driver_to_people_p50_ms": round(float(np.percentile(b, 50)), 2) if b.size else None,
        "driver_to_people_p99_ms": round(float(np.percentile(b, 99)), 2) if b.size else None,
        "rgbd_hz": round(rgbd.rates_out_hz.get("raw/rgbd/rgbd0", 0.0), 1) if rgbd else None,
        "gap_p50_ms": {k: round(float(np.percentile(v, 50)), 2) for k, v in gaps.items() if len(v) > 10},
        "fused_frames_skipped_by_detect": dropped(det1) - dropped(det0),
        "fused_frames_received_by_detect": received(det1) - received(det0),
        **memory,
        "cores": os.cpu_count(),
        "model": os.environ.get("FUSEWATCH_BENCH_MODEL"),
    }
