"""Zenoh transport per message size: from ``put`` in one process to the subscriber's callback in
another, over loopback TCP between two peers, as the service's processes talk.

The sizes are those the service sends: a health or people message, a laser scan, an RGB-D frame
(640x480 colour + depth) and a fused frame (colour, depth and thermal in float32, the unified
image). Each message carries its send time; both processes read the same host clock.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from bench.harness import register_measured
from service.bus import free_port

SIZES = {"people_1k": 1_000, "laser_10k": 10_000, "rgbd_1.5M": 1_536_000, "fused_3.7M": 3_686_000}
MESSAGES = 60  # per size
RATE_HZ = 30.0


def subscribe(endpoint: str, total: int) -> None:
    """The other process: prints one JSON line of every latency (ms) once ``total`` have come."""
    import threading

    import zenoh

    from service.bus import zenoh_config

    got: list[tuple[int, float]] = []
    done = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        now = time.time_ns()
        data = sample.payload.to_bytes()  # what the service's subscriptions do: one copy out
        got.append((len(data), (now - int.from_bytes(data[:8], "little")) / 1e6))
        if len(got) >= total:
            done.set()

    with zenoh.open(zenoh_config("peer", listen=[endpoint])) as z:
        z.declare_subscriber("bench/transport", on_sample)
        print("ready", flush=True)
        done.wait(120)
    print(json.dumps(got), flush=True)


@register_measured("transport")
def transport() -> dict:
    import zenoh

    from service.bus import zenoh_config

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    total = MESSAGES * len(SIZES)
    sub = subprocess.Popen([sys.executable, "-c", f"from bench.stages_transport import subscribe; "
                            f"subscribe({endpoint!r}, {total})"], stdout=subprocess.PIPE, text=True)
    try:
        assert sub.stdout is not None
        if sub.stdout.readline().strip() != "ready":
            raise RuntimeError("the subscriber process did not start")
        with zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"], connect=[endpoint])) as z:
            pub = z.declare_publisher("bench/transport", express=True)
            time.sleep(1.0)  # the link up and the subscription known
            for size in SIZES.values():
                body = bytearray(np.random.default_rng(0).integers(0, 255, size, dtype=np.uint8).tobytes())
                for _ in range(MESSAGES):
                    body[:8] = time.time_ns().to_bytes(8, "little")
                    pub.put(bytes(body))
                    time.sleep(1 / RATE_HZ)
        out, _ = sub.communicate(timeout=60)
    finally:
        if sub.poll() is None:
            sub.kill()
    got = json.loads(out.strip().splitlines()[-1])
    result: dict[str, object] = {"messages_per_size": MESSAGES, "rate_hz": RATE_HZ, "received": len(got)}
    for name, size in SIZES.items():
        lat = np.array([ms for n, ms in got if n == size])
        if lat.size:
            result[f"{name}_p50_ms"] = round(float(np.percentile(lat, 50)), 3)
            result[f"{name}_p99_ms"] = round(float(np.percentile(lat, 99)), 3)
    return result
