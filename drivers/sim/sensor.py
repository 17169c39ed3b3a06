"""What every simulated sensor shares: a rate and a capture clock with its own jitter, the one
simulated scene, and a key raw/<sensor>/<name> it publishes one kind of message on."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field

from drivers.sim.scene import build_scene, scene_epoch_ns
from schemas import Message
from service import keys
from service.config.kinds import SensorSpec
from service.runtime import Context, Output, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


class CaptureClock:
    """Capture stamps: the tick the runner calls the sensor on, with the sensor's clock jitter,
    never in the future; and the scene time they correspond to."""

    def __init__(self, jitter_ms: float, seed: int, epoch_ns: int) -> None:
        self.jitter_ms, self.epoch_ns = jitter_ms, epoch_ns
        self.rng = np.random.default_rng(seed)

    def stamp(self, ctx: Context) -> tuple[int, float]:
        """(capture stamp ns, scene time s) of the tick ``ctx`` is for."""
        j = self.jitter_ms
        jitter = int(np.clip(self.rng.normal(0.0, j), -3 * j, 3 * j) * 1e6) if j > 0 else 0
        stamp = min(ctx.tick_ns + jitter, ctx.now_ns)
        return stamp, (stamp - self.epoch_ns) / 1e9


class SimSensor(SensorSpec):
    """The fields every simulated sensor has; each kind sets its own default rate."""

    rate_hz: float = Field(10.0, gt=0, le=120)
    jitter_ms: float = Field(1.0, ge=0, le=50, description="capture clock jitter")

    @property
    def shows_sim_rig(self) -> bool:
        return True


class SimSensorStep(Step):
    """A simulated sensor's step: ticks at its rate over the scene of the configuration.

    ``seed`` tells the sensors' random streams apart (each is the scene's seed plus its own).
    """

    def __init__(self, spec: SimSensor, cfg: FusewatchConfig, sensor: str, message: type[Message], seed: int) -> None:
        super().__init__()
        self.spec, self.rate_hz = spec, spec.rate_hz
        self.key = keys.raw(sensor, spec.name)
        self.outputs: tuple[Output, ...] = (Output(self.key, message),)
        self.scene = build_scene(cfg.sim)
        self.clock = CaptureClock(spec.jitter_ms, cfg.sim.seed + seed, scene_epoch_ns(cfg.sim))
