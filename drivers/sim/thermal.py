"""Simulated radiometric thermal camera (320x240, 8.7 Hz): raw centikelvin counts."""

from __future__ import annotations

import time

from drivers.sim.clock import ticks
from drivers.sim.frames import CENTIKELVIN, make_cache, thermal_frame
from drivers.sim.render import thermal_view
from drivers.sim.scene import build_scene, scene_epoch_ns
from schemas import ThermalFrame
from service import keys
from service.config.sensors import SimThermal
from service.node import Node


def run(node: Node, spec: SimThermal) -> None:
    scene = build_scene(node.cfg.sim)
    cache = make_cache(thermal_view(), scene, color=False, temp=True)
    pub = node.bus.publisher(keys.raw("thermal", spec.name), ThermalFrame)
    for k, stamp, t in ticks(node, spec.rate_hz, spec.jitter_ms, scene_epoch_ns(node.cfg.sim), node.cfg.sim.seed + 2):
        t0 = time.perf_counter()
        counts, _ = thermal_frame(scene, cache, t, k)
        node.observe("render", time.perf_counter() - t0)
        pub.put(ThermalFrame(counts=counts, celsius_per_count=CENTIKELVIN, celsius_offset=-273.15), stamp, frame_id=spec.name)
