"""Simulated ToF camera (352x287, 35 Hz): range along the ray (m) and amplitude."""

from __future__ import annotations

from drivers.sim import rig
from drivers.sim.clock import ticks
from drivers.sim.frames import make_cache, tof_frame
from drivers.sim.render import tof_view
from drivers.sim.scene import build_scene, scene_epoch_ns
from schemas import ToFFrame
from service import keys
from service.config.sensors import SimToF
from service.node import Node


def run(node: Node, spec: SimToF) -> None:
    scene = build_scene(node.cfg.sim)
    cache = make_cache(tof_view(), scene, color=False, temp=False)
    pub = node.bus.publisher(keys.raw("tof", spec.name), ToFFrame)
    for k, stamp, t in ticks(node, spec.rate_hz, spec.jitter_ms, scene_epoch_ns(node.cfg.sim), node.cfg.sim.seed + 3):
        if not pub.has_subscribers:  # nobody uses the ToF camera now: skip the rendering
            node.info["idle_frames"] = int(node.info.get("idle_frames", 0)) + 1
            continue
        depth, amp = tof_frame(scene, cache, t, k)
        pub.put(ToFFrame(depth_m=depth, amplitude=amp, intrinsics=rig.TOF_INTRINSICS), stamp, frame_id=spec.name)
