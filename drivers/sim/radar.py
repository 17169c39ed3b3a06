"""Simulated 60 GHz FMCW radar (20 Hz): ADC cubes [4 rx, 24 chirps, 64 samples] with parameters."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field

from drivers.sim import rig
from drivers.sim.body import torso_center
from drivers.sim.radar_cube import NOISE_AMPLITUDE, ChirpParams, radar_cube
from drivers.sim.scene import Scene
from drivers.sim.sensor import SimSensor, SimSensorStep
from schemas import RadarCube, SimTruth, TruthPerson
from schemas.messages import vec3
from service import keys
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
    publish_truth: bool = Field(False, description="publish sim/truth for every frame (the radar-only rig, which has "
                                                   "no camera to publish it); visible = in the radar's field of view")

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return SimRadarStep(self, cfg)


def cube_message(adc: np.ndarray, p: ChirpParams) -> RadarCube:
    return RadarCube(adc=adc, carrier_hz=p.carrier_hz, bandwidth_hz=p.bandwidth_hz, sample_rate_hz=p.sample_rate_hz,
                     chirp_duration_s=p.chirp_duration_s, chirp_period_s=p.chirp_period_s, num_tx=1,
                     rx_positions_lambda=list(p.rx_positions_lambda))


class SimRadarStep(SimSensorStep):
    def __init__(self, spec: SimRadar, cfg: FusewatchConfig) -> None:
        super().__init__(spec, cfg, seed=7)
        self.params = ChirpParams()
        self.rng = np.random.default_rng(cfg.sim.seed + 6)  # receiver noise
        self.noise = NOISE_AMPLITUDE * 10 ** (spec.noise_db / 20)
        self.spec: SimRadar = spec

    def capture(self, tick: int, stamp: int, t: float, ctx: Context) -> list[Emit]:
        cube = radar_cube(self.scene, t, self.params, self.rng, self.noise)
        out = [Emit(self.key, cube_message(cube, self.params), stamp, frame_id=self.spec.name)]
        if self.spec.publish_truth and ctx.wanted(keys.SIM_TRUTH):
            out.append(Emit(keys.SIM_TRUTH, radar_truth(self.scene, t), stamp, frame_id=self.spec.name))
        return out


RADAR_FOV_RAD = math.radians(60.0)  # half the field of view
RADAR_RANGE_M = 4.5


def radar_truth(scene: Scene, t: float) -> SimTruth:
    """Where everyone is, and whether the radar can see them: within its range and field of view
    (the radar sits at the base origin, looking along +x)."""
    people = []
    for s in scene.people(t):
        c = torso_center(s)
        rng = float(math.hypot(c[0], c[1]))
        visible = rng <= RADAR_RANGE_M and abs(math.atan2(c[1], c[0])) <= RADAR_FOV_RAD
        people.append(TruthPerson(id=s.id, distance_m=rng, position_m=vec3(c), temperature_c=s.walker.skin_c,
                                  velocity_mps=(float(s.velocity[0]), float(s.velocity[1])), visible=visible,
                                  visible_fraction=1.0 if visible else 0.0))
    return SimTruth(scenario=scene.cfg.scenario, people=people, calibrations=rig.calibrations())
