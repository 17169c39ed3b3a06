"""The whole sensing chain on the simulated scene, in one process and in simulated time.

Frames are made by the same functions the sim drivers use, fused by the fusion worker's code,
and detected by the detection pipeline, with the thermal camera at its own rate (so the
RGB-D / thermal skew is as in the live system). Used by tests, benchmarks and ``fusewatch eval --sim``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from drivers.sim import rig
from drivers.sim.frames import make_cache, rgbd_frame, thermal_frame, truth, unoccluded_pixels
from drivers.sim.radar_cube import ChirpParams, radar_cube
from drivers.sim.render import Layers, draw_people, rgb_view, thermal_view
from drivers.sim.scene import build_scene
from schemas import FusedFrame, People, RadarTargets, SimTruth
from service.config import DetectWorker, SimScene
from service.detect.pipeline import DetectionPipeline
from service.fusion.model import SIM_RIG
from service.fusion.register import Registrar, depth_to_m
from service.fusion.unified import parse_form, unify
from service.radar.chain import ChainConfig, RadarChain
from service.radar.worker import cube_params, to_message
from service.config.workers import RadarMount
from drivers.sim.radar import cube_message


@dataclass
class SimStep:
    t: float
    stamp_ns: int
    fused: FusedFrame
    truth: SimTruth
    people: People | None = None


class SimChain:
    def __init__(self, scene: SimScene, rgb_hz: float = 30.0, thermal_hz: float = 8.7, radar: bool = False,
                 form: str = "gray:0.3") -> None:
        self.scene = build_scene(scene)
        self.rgb_cache = make_cache(rgb_view(), self.scene, color=True, temp=False)
        self.th_cache = make_cache(thermal_view(), self.scene, color=False, temp=True)
        self.registrar = Registrar(SIM_RIG, rig.RGB_SIZE)
        self.rgb_hz, self.thermal_hz = rgb_hz, thermal_hz
        self.form = parse_form(form)
        self.radar = radar
        self.chirp = ChirpParams()
        self.rng = np.random.default_rng(scene.seed)
        self._thermal: tuple[float, np.ndarray] | None = None
        self.radar_chain: RadarChain | None = None

    def thermal_at(self, t: float) -> tuple[float, np.ndarray]:
        """The latest thermal frame captured at or before t (the camera ticks at its own rate)."""
        tt = math.floor(t * self.thermal_hz) / self.thermal_hz
        if self._thermal is None or self._thermal[0] != tt:
            counts, _ = thermal_frame(self.scene, self.th_cache, tt, int(tt * self.thermal_hz))
            self._thermal = (tt, counts.astype(np.float32) * np.float32(0.01) - np.float32(273.15))
        return self._thermal

    def frame(self, k: int, with_truth: bool = True) -> SimStep:
        t = k / self.rgb_hz
        color, depth, ids = rgbd_frame(self.scene, self.rgb_cache, t, k)
        d = depth_to_m(depth, "mm")
        tt, tc = self.thermal_at(t)
        thermal = self.registrar.warp(tc, d)
        fused = FusedFrame(color=color, depth_m=d, thermal_c=thermal, unified=unify(self.form, color, thermal, d),
                           unified_form=str(self.form), intrinsics=rig.RGB_INTRINSICS, calibration_version="sim-truth",
                           thermal_stamp_ns=int(tt * 1e9), skew_ns=int((tt - t) * 1e9))
        tr = SimTruth(people=[])
        if with_truth:
            tids = np.zeros((rig.THERMAL_SIZE[1], rig.THERMAL_SIZE[0]), np.uint8)
            draw_people(thermal_view(), Layers(ids=tids), self.scene.people(t), self.scene.ambient_c)
            tr = truth(self.scene, t, ids, tids, None, unoccluded_pixels(self.scene, self.rgb_cache, t))
        return SimStep(t, int(t * 1e9), fused, tr)

    def radar_targets(self, t: float) -> RadarTargets:
        msg = cube_message(radar_cube(self.scene, t, self.chirp, self.rng), self.chirp)
        if self.radar_chain is None:
            self.radar_chain = RadarChain(cube_params(msg), ChainConfig())
        return to_message(self.radar_chain.process(msg.adc).targets, RadarMount())

    def run(self, pipeline: DetectionPipeline, frames: int, start: int = 0) -> Iterator[SimStep]:
        for k in range(start, start + frames):
            step = self.frame(k)
            radar = self.radar_targets(step.t) if self.radar else None
            step.people = pipeline.step(step.fused, step.stamp_ns, radar)
            yield step


def default_pipeline(**overrides: object) -> DetectionPipeline:
    return DetectionPipeline(DetectWorker(**overrides))
