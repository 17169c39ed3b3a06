"""Simulated 2D laser (180°, 0.5° steps, 10 m) at knee height: walls, and people as pairs of legs."""

from __future__ import annotations

import numpy as np

from drivers.sim.clock import ticks
from drivers.sim.frames import LASER_ANGLES, laser_scan
from drivers.sim.scene import build_scene, scene_epoch_ns
from schemas import LaserScan
from service import keys
from service.config.sensors import SimLaser
from service.node import Node


def run(node: Node, spec: SimLaser) -> None:
    scene = build_scene(node.cfg.sim)
    rng = np.random.default_rng(node.cfg.sim.seed + 5)
    pub = node.bus.publisher(keys.raw("laser", spec.name), LaserScan)
    step = float(LASER_ANGLES[1] - LASER_ANGLES[0])
    for _, stamp, t in ticks(node, spec.rate_hz, spec.jitter_ms, scene_epoch_ns(node.cfg.sim), node.cfg.sim.seed + 4):
        ranges = laser_scan(scene, t, rng)
        pub.put(LaserScan(angle_min_rad=float(LASER_ANGLES[0]), angle_increment_rad=step, range_min_m=0.05,
                          range_max_m=10.0, ranges_m=ranges), stamp, frame_id=spec.name)
