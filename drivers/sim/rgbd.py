"""Simulated RGB-D camera (640x480, 30 Hz): colour, depth in mm or Kinect raw, and sim/truth."""

from __future__ import annotations

import time

import numpy as np

from drivers.sim import rig
from drivers.sim.clock import ticks
from drivers.sim.frames import make_cache, rgbd_frame, truth, unoccluded_pixels
from drivers.sim.render import Layers, draw_people, rgb_view, thermal_view, tof_view
from drivers.sim.scene import build_scene, scene_epoch_ns
from schemas import RGBDFrame, SimTruth
from schemas.messages import KinectDepthModel
from service import keys
from service.config.sensors import SimRGBD
from service.node import Node


def run(node: Node, spec: SimRGBD) -> None:
    scene = build_scene(node.cfg.sim)
    cache = make_cache(rgb_view(), scene, color=True, temp=False)
    views = {"thermal": thermal_view(), "tof": tof_view()}
    pub = node.bus.publisher(keys.raw("rgbd", spec.name), RGBDFrame)
    truth_pub = node.bus.publisher(keys.SIM_TRUTH, SimTruth) if spec.publish_truth else None
    node.info["scenario"] = scene.cfg.scenario
    for k, stamp, t in ticks(node, spec.rate_hz, spec.jitter_ms, scene_epoch_ns(node.cfg.sim), node.cfg.sim.seed + 1):
        t0 = time.perf_counter()
        color, depth, ids = rgbd_frame(scene, cache, t, k, spec.depth_encoding)
        frame = RGBDFrame(color=color, depth=depth, depth_encoding=spec.depth_encoding,
                          kinect_model=KinectDepthModel() if spec.depth_encoding == "kinect_raw" else None,
                          intrinsics=rig.RGB_INTRINSICS)
        node.observe("render", time.perf_counter() - t0)
        pub.put(frame, stamp, frame_id=spec.name)
        if truth_pub is not None and truth_pub.has_subscribers:  # truth costs a few ms: only when wanted
            other = {}
            states = scene.people(t)
            for name, view in views.items():
                other[name] = np.zeros((view.size[1], view.size[0]), np.uint8)
                draw_people(view, Layers(ids=other[name]), states, scene.ambient_c)
            tr = truth(scene, t, ids, other["thermal"], other["tof"], unoccluded_pixels(scene, cache, t))
            truth_pub.put(tr, stamp, frame_id=spec.name)
