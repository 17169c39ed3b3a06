"""Simulated RGB-D camera (640x480, 30 Hz): colour, depth in mm or Kinect raw, and sim/truth."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field

from drivers.sim import rig
from drivers.sim.frames import KINECT, make_cache, rgbd_frame, unoccluded_pixels
from drivers.sim.render import rgb_view, thermal_view, tof_view
from drivers.sim.rgbd_source import scene_truth
from drivers.sim.sensor import SimSensor, SimSensorStep
from schemas import RGBDFrame, SimTruth
from service import keys
from service.config.kinds import driver
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


@driver(sensor="rgbd")
class SimRGBD(SimSensor):
    kind: Literal["sim_rgbd"] = "sim_rgbd"
    rate_hz: float = Field(30.0, gt=0, le=120)
    depth_encoding: Literal["mm", "kinect_raw", "none"] = Field(
        "mm", description="mm, kinect_raw (11-bit values and their model, as the paper's Kinect), or none: a colour "
                          "camera with no depth (the camera-laser rig's IP camera)")
    publish_truth: bool = Field(True, description="publish sim/truth for every frame")

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return SimRGBDStep(self, cfg)


class SimRGBDStep(SimSensorStep):
    def __init__(self, spec: SimRGBD, cfg: FusewatchConfig) -> None:
        super().__init__(spec, cfg, seed=1)
        self.spec: SimRGBD = spec
        self.cache = make_cache(rgb_view(), self.scene, color=True, temp=False)
        self.views = {"thermal": thermal_view(), "tof": tof_view()}
        self.info["scenario"] = self.scene.cfg.scenario

    def capture(self, tick: int, stamp: int, t: float, ctx: Context) -> list[Emit]:
        t0 = time.perf_counter()
        encoding = self.spec.depth_encoding
        color, depth, ids = rgbd_frame(self.scene, self.cache, t, tick, "mm" if encoding == "none" else encoding)
        frame = RGBDFrame(color=color, depth=None if encoding == "none" else depth,
                          depth_encoding="mm" if encoding == "none" else encoding,
                          kinect_model=KINECT if encoding == "kinect_raw" else None, intrinsics=rig.RGB_INTRINSICS)
        ctx.observe("render", time.perf_counter() - t0)
        out = [Emit(self.key, frame, stamp, frame_id=self.spec.name)]
        if self.spec.publish_truth and ctx.wanted(keys.SIM_TRUTH):  # truth costs a few ms: only when wanted
            out.append(Emit(keys.SIM_TRUTH, self.truth(t, ids), stamp, frame_id=self.spec.name))
        return out

    def truth(self, t: float, ids: np.ndarray) -> SimTruth:
        return scene_truth(self.scene, self.views, unoccluded_pixels(self.scene, self.cache, t), t, ids)
