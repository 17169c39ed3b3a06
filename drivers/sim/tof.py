"""Simulated ToF camera (352x287, 35 Hz): range along the ray (m) and amplitude."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from pydantic import Field

from drivers.sim import rig
from drivers.sim.frames import make_cache, person_ids, tof_frame, truth, unoccluded_pixels
from drivers.sim.render import rgb_view, tof_view
from drivers.sim.sensor import SimSensor, SimSensorStep
from schemas import ToFFrame
from service import keys
from service.config.kinds import driver
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


@driver(sensor="tof")
class SimToF(SimSensor):
    kind: Literal["sim_tof"] = "sim_tof"
    rate_hz: float = Field(35.0, gt=0, le=120)
    jitter_ms: float = Field(1.0, ge=0, le=50)
    publish_truth: bool = Field(False, description="publish sim/truth for every frame (the tof-radar rig, which has "
                                                   "no RGB-D camera to publish it)")

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return SimToFStep(self, cfg)


class SimToFStep(SimSensorStep):
    def __init__(self, spec: SimToF, cfg: FusewatchConfig) -> None:
        super().__init__(spec, cfg, seed=3)
        self.spec: SimToF = spec
        self.cache = make_cache(tof_view(), self.scene, color=False, temp=False)
        if spec.publish_truth:
            self.rgb_cache = make_cache(rgb_view(), self.scene, color=False, temp=False)
        self.info["idle_frames"] = 0

    def skip(self, ctx: Context) -> bool:
        return not ctx.wanted(self.key)  # nobody uses the ToF camera now: no rendering

    def capture(self, tick: int, stamp: int, t: float, ctx: Context) -> list[Emit]:
        depth, amp, ids = tof_frame(self.scene, self.cache, t, tick)
        out = [Emit(self.key, ToFFrame(depth_m=depth, amplitude=amp, intrinsics=rig.TOF_INTRINSICS), stamp,
                    frame_id=self.spec.name)]
        if self.spec.publish_truth and ctx.wanted(keys.SIM_TRUTH):
            states = self.scene.people(t)
            rgb_ids = person_ids(self.scene, rgb_view(), states, t)
            out.append(Emit(keys.SIM_TRUTH, truth(self.scene, t, rgb_ids, None, ids,
                                                  unoccluded_pixels(self.scene, self.rgb_cache, t)), stamp,
                            frame_id=self.spec.name))
        return out
