"""Simulated radiometric thermal camera (320x240, 8.7 Hz): raw centikelvin counts."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Literal

from pydantic import Field

from drivers.sim.frames import make_cache, thermal_frame, thermal_message
from drivers.sim.render import thermal_view
from drivers.sim.sensor import SimSensor, SimSensorStep
from service.config.kinds import driver
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


@driver(sensor="thermal")
class SimThermal(SimSensor):
    kind: Literal["sim_thermal"] = "sim_thermal"
    rate_hz: float = Field(8.7, gt=0, le=60)
    jitter_ms: float = Field(2.0, ge=0, le=50)

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return SimThermalStep(self, cfg)


class SimThermalStep(SimSensorStep):
    def __init__(self, spec: SimThermal, cfg: FusewatchConfig) -> None:
        super().__init__(spec, cfg, seed=2)
        self.cache = make_cache(thermal_view(), self.scene, color=False, temp=True)

    def capture(self, tick: int, stamp: int, t: float, ctx: Context) -> list[Emit]:
        t0 = time.perf_counter()
        counts, _ = thermal_frame(self.scene, self.cache, t, tick)
        ctx.observe("render", time.perf_counter() - t0)
        return [Emit(self.key, thermal_message(counts), stamp, frame_id=self.spec.name)]
