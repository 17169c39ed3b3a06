"""The ROS 2 process (`fusewatch bench ros2`): what it costs and what it adds to people's latency.

The bench publishes `people` (six people) and `obstacles` at 30 Hz from here, as the detect
worker would; `fusewatch node ros2` runs as the supervisor would start it; a ROS node (a plain
Zenoh session) subscribes to the Detection3DArray and MarkerArray topics. Latency is measured to
two subscribers in this process, each against the message's capture stamp: fusewatch's own
`people` (the floor: the bus alone) and the ROS Detection3DArray (its header stamp is the same
capture stamp); what the ROS 2 process adds is the difference. CPU is the process's own
user + system time over the run (/proc/<pid>/stat), as a share of one core.
"""

from __future__ import annotations

import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from bench.harness import cpu_s, register_measured
from service.runtime.children import start_fusewatch

RATE_HZ, WARMUP_S, DURATION_S = 30.0, 6.0, 20.0
CONFIG = """robot = "bench"
[zenoh]
listen = ["{ep}"]
[ros2]
enabled = true
router = []
[ros2.topics.markers]
rate_hz = {markers_hz}
"""


def _people(stamp_ns: int, k: int) -> tuple[object, object]:
    from schemas import Obstacle, Obstacles, People, Person

    ps = [Person(id=i, stamp_ns=stamp_ns, bbox=[100.0 * i, 50.0, 60.0, 180.0], confidence=0.9, sources=["rgbd0"],
                 distance_m=2.0 + i, position_m=[2.0 + i, 0.3 * i - 0.8, 1.0], temperature_c=34.0,
                 velocity_mps=[0.5, 0.1], speed_mps=0.51, heading_rad=0.2, age_s=k / RATE_HZ) for i in range(6)]
    return People(people=ps), Obstacles(obstacles=[Obstacle(id=p.id, center_m=p.position_m[:2], radius_m=0.5,
                                                            velocity_mps=p.velocity_mps) for p in ps])


def _stamp_readers() -> tuple[object, object]:
    """How each subscriber reads a message's capture stamp: fusewatch's header, the ROS header."""
    from schemas import decode
    from service.ros2 import types

    def ros_stamp(payload: bytes) -> int:
        h = types.from_cdr(payload, types.DETECTIONS).header
        return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)

    def our_stamp(payload: bytes) -> int:
        return decode(payload).header.stamp_ns

    return our_stamp, ros_stamp


def _publish(bus: object, proc: subprocess.Popen[bytes], measuring: threading.Event) -> float:
    """People and obstacles at RATE_HZ for the warm-up and the run; the process's CPU over the run."""
    from schemas import Obstacles, People

    people, obstacles = bus.publisher("people", People), bus.publisher("obstacles", Obstacles)  # type: ignore[attr-defined]
    t_end, k, cpu0, t0 = time.monotonic() + WARMUP_S + DURATION_S, 0, None, 0.0
    while time.monotonic() < t_end:
        if cpu0 is None and time.monotonic() > t_end - DURATION_S:
            measuring.set()
            cpu0, t0 = cpu_s(proc.pid), time.monotonic()
        stamp = time.time_ns()
        p, o = _people(stamp, k)
        people.put(p, stamp)
        obstacles.put(o, stamp)
        k += 1
        time.sleep(max(0.0, (1.0 / RATE_HZ) - (time.time_ns() - stamp) / 1e9))
    cpu = (cpu_s(proc.pid) - (cpu0 or 0.0)) / (time.monotonic() - t0)
    measuring.clear()
    return cpu


@register_measured("ros2")
def ros2() -> dict:
    """At the default markers' rate (10 Hz), and with a MarkerArray for every people message."""
    out = _measure(10.0)
    at_30 = _measure(RATE_HZ)
    out["markers_at_30_hz"] = {k: at_30[k] for k in ("cpu_core_fraction", "ros_p50_ms", "ros_p99_ms", "added_p50_ms")}
    return out


def _measure(markers_hz: float) -> dict:
    import zenoh

    from service.bus import Bus, free_endpoint, zenoh_config
    from service.ros2 import types, wire

    ep = free_endpoint()
    cfg = Path(tempfile.mkdtemp()) / "ros2.toml"
    cfg.write_text(CONFIG.format(ep=ep, markers_hz=markers_hz))
    lat = {"fusewatch": [], "ros": []}  # type: dict[str, list[float]]
    lock, measuring = threading.Lock(), threading.Event()

    def keep(which: str, stamp_of):  # type: ignore[no-untyped-def]
        def on_sample(s: zenoh.Sample) -> None:
            now = time.time_ns()
            if measuring.is_set():
                with lock:
                    lat[which].append((now - stamp_of(s.payload.to_bytes())) / 1e6)
        return on_sample

    our_stamp, ros_stamp = _stamp_readers()
    with zenoh.open(zenoh_config("peer", listen=[ep])) as z:
        proc = start_fusewatch("node", "ros2", "--config", str(cfg), "--connect", ep, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        try:
            z.declare_subscriber("fusewatch/bench/people", keep("fusewatch", our_stamp))
            h = types.type_hash(types.DETECTIONS)
            z.declare_subscriber(f"0/bench/people/{wire.dds_type_name(types.DETECTIONS)}/{h}", keep("ros", ros_stamp))
            z.declare_subscriber(f"0/bench/people/markers/{wire.dds_type_name(types.MARKERS)}/*", lambda s: None)
            z.declare_subscriber(f"0/bench/obstacles/{wire.dds_type_name(types.POINTS)}/*", lambda s: None)
            cpu = _publish(Bus(z, "bench", "detect"), proc, measuring)
        finally:
            proc.terminate()
            proc.wait(10)
    floor, ros = np.array(lat["fusewatch"]), np.array(lat["ros"])
    if ros.size == 0:
        raise RuntimeError(f"no Detection3DArray came from the ros2 process (exit {proc.returncode}; try "
                           f"`fusewatch node ros2 --config {cfg}`)")
    return {"rate_hz": RATE_HZ, "markers_hz": markers_hz, "people_each": 6, "seconds": DURATION_S, "ros_samples": int(ros.size),
            "people_sent": int(floor.size), "cpu_core_fraction": round(cpu, 4),
            "people_p50_ms": round(float(np.median(floor)), 3), "ros_p50_ms": round(float(np.median(ros)), 3),
            "ros_p99_ms": round(float(np.percentile(ros, 99)), 3),
            "added_p50_ms": round(float(np.median(ros) - np.median(floor)), 3)}
