"""Simulated sensors: what each costs per frame (its step's on_tick, as the runner calls it, with
someone subscribed), and per second at its nominal rate as a share of one core."""

from __future__ import annotations

import time
from typing import Any

from bench.harness import register_measured

FRAMES = 60


@register_measured("sim")
def sim_sensors() -> dict[str, Any]:
    from service.config import FusewatchConfig
    from service.config.kinds import drivers
    from service.runtime import Context

    cfg = FusewatchConfig()
    per_frame: dict[str, float] = {}
    core: dict[str, float] = {}

    def cost(kind: str, wanted: bool) -> tuple[float, float]:
        spec = drivers()[kind].spec.model_validate({"name": "s0", "kind": kind})
        step = spec.make_step(cfg)
        rate = float(getattr(spec, "rate_hz", 10.0))
        times = []
        for k in range(FRAMES + 5):
            now = time.time_ns()
            t0 = time.perf_counter()
            step.on_tick(k, Context(now_ns=now, tick_ns=now, wanted=lambda key: wanted or "/truth" not in key))
            if k >= 5:
                times.append(time.perf_counter() - t0)
        ms = sorted(times)[len(times) // 2] * 1000
        return round(ms, 3), round(ms * rate / 10.0, 1)  # % of one core: ms a frame x frames a second / 10

    for kind in ("sim_rgbd", "sim_thermal", "sim_radar", "sim_tof", "sim_laser"):
        per_frame[kind], core[kind] = cost(kind, wanted=False)
    per_frame["sim_rgbd+truth"], core["sim_rgbd+truth"] = cost("sim_rgbd", wanted=True)
    default = ("sim_rgbd", "sim_thermal", "sim_radar", "sim_laser")
    return {"stage": "sim", "per_frame_ms": per_frame, "core_percent_at_rate": core,
            "default_run_core_percent": round(sum(core[k] for k in default), 1), "target_core_percent": 35.0,
            "note": "sim/truth is rendered only when someone subscribes to it (+truth: when they do); "
                    "the default run has no ToF camera"}
