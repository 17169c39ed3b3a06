"""Simulated cameras of the terrain rig: a colour camera and a far-IR camera looking at the
outdoor terrain scene (terrain_scene.py), each either through a mirror (``view = "omni"``, the
paper's O-D cameras) or as an ordinary camera (``view = "camera"``)."""

from __future__ import annotations

import functools
import time
from typing import TYPE_CHECKING, Literal

import cv2
import numpy as np
from pydantic import Field

from drivers.sim.frames import CENTIKELVIN, KELVIN_OFFSET_C, thermal_message
from drivers.sim.sensor import SimSensor, SimSensorStep
from drivers.sim.terrain_scene import TerrainWorld, build_world, frame, mirror_maps, person_boxes, through_mirror, window
from schemas import RGBDFrame, SimTruth, TruthPerson
from schemas.messages import Intrinsics
from service import keys
from service.config.kinds import driver
from service.runtime import Context, Emit, Step
from service.terrain.omni import ParabolicMirror

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

MIRROR_SHARES = (1 / 12, 23 / 48, 1 / 3)  # inner, outer, horizon radius as shares of the image height


def sim_mirror(width: int, height: int) -> ParabolicMirror:
    """The simulated mirror of an image this size: centred, radii a fixed share of its height
    (for 640x480: inner 40, outer 230, horizon 160 px; what deploy/rigs/omni-terrain.toml says)."""
    inner, outer, horizon = (s * height for s in MIRROR_SHARES)
    return ParabolicMirror((width / 2, height / 2), inner, outer, horizon)


@functools.lru_cache(maxsize=2)
def world(seed: int, people: int) -> TerrainWorld:
    return build_world(seed, people=people)


class SimTerrainCamera(SimSensor):
    view: Literal["omni", "camera"] = Field("omni", description="through a mirror, or an ordinary camera")
    width: int = Field(640, ge=64, le=1920)
    height: int = Field(480, ge=48, le=1080)
    centre_deg: float = Field(0.0, description="view = camera: the bearing it looks at")
    fov_deg: float = Field(60.0, gt=5, le=120, description="view = camera: horizontal field of view")


class SimTerrainStep(SimSensorStep):
    def __init__(self, spec: SimTerrainCamera, cfg: FusewatchConfig, seed: int) -> None:
        super().__init__(spec, cfg, seed)
        self.spec: SimTerrainCamera = spec
        self.world = world(cfg.sim.seed, cfg.sim.people)
        self.size = (spec.width, spec.height)
        self.maps = mirror_maps(self.world.shape, sim_mirror(*self.size), self.size) if spec.view == "omni" else None

    def render(self, image: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        if self.maps is not None:
            return through_mirror(image, self.maps, interpolation)
        return window(image, self.spec.centre_deg, self.spec.fov_deg, self.size, self.world.shape[0], interpolation)


@driver(sensor="rgbd")
class SimTerrainColor(SimTerrainCamera):
    kind: Literal["sim_terrain_rgb"] = "sim_terrain_rgb"
    rate_hz: float = Field(10.0, gt=0, le=60)
    publish_truth: bool = Field(True, description="publish sim/truth: each person's bearing and distance")

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return SimTerrainColorStep(self, cfg)


class SimTerrainColorStep(SimTerrainStep):
    def __init__(self, spec: SimTerrainColor, cfg: FusewatchConfig) -> None:
        super().__init__(spec, cfg, seed=11)
        self.truth = spec.publish_truth
        w, h = self.size
        # what an ordinary camera of this field of view has; a mirror image has no pinhole, and the
        # terrain worker unwraps it with the mirror of its configuration instead
        self.intrinsics = Intrinsics(fx=w / 2 / np.tan(np.deg2rad(spec.fov_deg) / 2), fy=w / 2 / np.tan(
            np.deg2rad(spec.fov_deg) / 2), cx=(w - 1) / 2, cy=(h - 1) / 2)

    def capture(self, tick: int, stamp: int, t: float, ctx: Context) -> list[Emit]:
        t0 = time.perf_counter()
        bgr, _, _ = frame(self.world, t)
        out = [Emit(self.key, RGBDFrame(color=self.render(bgr), intrinsics=self.intrinsics), stamp,
                    frame_id=self.spec.name)]
        ctx.observe("render", time.perf_counter() - t0)
        if self.truth and ctx.wanted(keys.SIM_TRUTH):
            out.append(Emit(keys.SIM_TRUTH, truth(self.world, t), stamp, frame_id=self.spec.name))
        return out


def truth(w: TerrainWorld, t: float) -> SimTruth:
    """Where each person is: on the ground around the robot at their bearing."""
    people = []
    for (pid, bearing, _), p in zip(person_boxes(w, t), w.people):
        xy = (p.distance_m * np.cos(bearing), p.distance_m * np.sin(bearing))
        v = p.omega_radps * p.distance_m
        people.append(TruthPerson(id=pid, distance_m=p.distance_m, position_m=(xy[0], xy[1], 0.0),
                                  temperature_c=p.walker.skin_c, velocity_mps=(-v * np.sin(bearing), v * np.cos(bearing)),
                                  visible=True, visible_fraction=1.0))
    return SimTruth(scenario="terrain", people=people)


@driver(sensor="thermal")
class SimTerrainThermal(SimTerrainCamera):
    kind: Literal["sim_terrain_ir"] = "sim_terrain_ir"
    rate_hz: float = Field(8.7, gt=0, le=60)
    width: int = Field(320, ge=64, le=1920)
    height: int = Field(240, ge=48, le=1080)

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return SimTerrainThermalStep(self, cfg)


class SimTerrainThermalStep(SimTerrainStep):
    def __init__(self, spec: SimTerrainThermal, cfg: FusewatchConfig) -> None:
        super().__init__(spec, cfg, seed=12)
        self.last_celsius: np.ndarray | None = None  # what the last frame's counts say, for scoring

    def capture(self, tick: int, stamp: int, t: float, ctx: Context) -> list[Emit]:
        t0 = time.perf_counter()
        _, celsius, _ = frame(self.world, t)
        kelvin = self.render(celsius - KELVIN_OFFSET_C)  # 0 K outside the mirror ring: no reading
        counts = np.clip(np.round(kelvin / CENTIKELVIN), 0, 65535).astype(np.uint16)
        ctx.observe("render", time.perf_counter() - t0)
        message = thermal_message(counts)
        self.last_celsius = message.celsius()
        return [Emit(self.key, message, stamp, frame_id=self.spec.name)]
