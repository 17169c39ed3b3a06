"""Simulated 2D laser (180°, 0.5° steps, 10 m) at knee height: walls, and people as pairs of legs."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field

from drivers.sim.frames import LASER_ANGLES, laser_scan
from drivers.sim.sensor import SimSensor, SimSensorStep
from schemas import LaserScan
from service.config.kinds import driver
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


@driver(sensor="laser")
class SimLaser(SimSensor):
    kind: Literal["sim_laser"] = "sim_laser"
    rate_hz: float = Field(10.0, gt=0, le=100)
    jitter_ms: float = Field(1.0, ge=0, le=50)

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return SimLaserStep(self, cfg)


class SimLaserStep(SimSensorStep):
    def __init__(self, spec: SimLaser, cfg: FusewatchConfig) -> None:
        super().__init__(spec, cfg, seed=4)
        self.rng = np.random.default_rng(cfg.sim.seed + 5)  # range noise

    def capture(self, tick: int, stamp: int, t: float, ctx: Context) -> list[Emit]:
        scan = LaserScan(angle_min_rad=float(LASER_ANGLES[0]), angle_increment_rad=float(LASER_ANGLES[1] - LASER_ANGLES[0]),
                         range_min_m=0.05, range_max_m=10.0, ranges_m=laser_scan(self.scene, t, self.rng))
        return [Emit(self.key, scan, stamp, frame_id=self.spec.name)]
