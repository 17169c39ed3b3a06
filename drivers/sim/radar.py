"""Simulated 60 GHz FMCW radar (20 Hz): ADC cubes [4 rx, 24 chirps, 64 samples] with parameters."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field

from drivers.sim.radar_cube import NOISE_AMPLITUDE, ChirpParams, radar_cube
from drivers.sim.sensor import SimSensor, SimSensorStep
from schemas import RadarCube
from service.config.kinds import driver
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


@driver(sensor="radar")
class SimRadar(SimSensor):
    kind: Literal["sim_radar"] = "sim_radar"
    rate_hz: float = Field(20.0, gt=0, le=100)
    jitter_ms: float = Field(1.0, ge=0, le=50)
    noise_db: float = Field(0.0, description="noise floor relative to the default")

    def step(self, cfg: FusewatchConfig) -> Step:
        return SimRadarStep(self, cfg)


def cube_message(adc: np.ndarray, p: ChirpParams) -> RadarCube:
    return RadarCube(adc=adc, carrier_hz=p.carrier_hz, bandwidth_hz=p.bandwidth_hz, sample_rate_hz=p.sample_rate_hz,
                     chirp_duration_s=p.chirp_duration_s, chirp_period_s=p.chirp_period_s, num_tx=1,
                     rx_positions_lambda=list(p.rx_positions_lambda))


class SimRadarStep(SimSensorStep):
    def __init__(self, spec: SimRadar, cfg: FusewatchConfig) -> None:
        super().__init__(spec, cfg, "radar", RadarCube, seed=7)
        self.params = ChirpParams()
        self.rng = np.random.default_rng(cfg.sim.seed + 6)  # receiver noise
        self.noise = NOISE_AMPLITUDE * 10 ** (spec.noise_db / 20)

    def on_tick(self, tick: int, ctx: Context) -> list[Emit]:
        stamp, t = self.clock.stamp(ctx)
        cube = radar_cube(self.scene, t, self.params, self.rng, self.noise)
        return [Emit(self.key, cube_message(cube, self.params), stamp, frame_id=self.spec.name)]
