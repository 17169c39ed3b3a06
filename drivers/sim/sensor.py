"""What every simulated sensor shares: a rate and a capture clock with its own jitter, the one
simulated scene, a key raw/<sensor>/<name> it publishes one kind of message on, and frames
rendered ahead of their capture time."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np
from pydantic import Field

from drivers.sim.scene import build_scene, scene_epoch_ns
from schemas import SimTruth
from service import keys
from service.config.kinds import SensorSpec
from service.runtime import Context, Emit, Output, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


class CaptureClock:
    """Capture stamps: the time a tick is due less the sensor's jitter (a frame is taken a little
    before its host reads it, never after), and the scene time they correspond to."""

    def __init__(self, jitter_ms: float, seed: int, epoch_ns: int) -> None:
        self.jitter_ms, self.epoch_ns = jitter_ms, epoch_ns
        self.rng = np.random.default_rng(seed)

    def stamp(self, tick_ns: int) -> tuple[int, float]:
        """(capture stamp ns, scene time s) of the tick due at ``tick_ns``."""
        j = self.jitter_ms
        jitter = int(min(abs(self.rng.normal(0.0, j)), 3 * j) * 1e6) if j > 0 else 0
        stamp = tick_ns - jitter
        return stamp, (stamp - self.epoch_ns) / 1e9


class SimSensor(SensorSpec):
    """The fields every simulated sensor has; each kind sets its own default rate."""

    simulated: ClassVar[bool] = True

    rate_hz: float = Field(10.0, gt=0, le=120)
    jitter_ms: float = Field(1.0, ge=0, le=50, description="capture clock jitter")

    @property
    def shows_sim_rig(self) -> bool:
        return True

    def outputs(self) -> tuple[Output, ...]:
        # the kinds that can publish the scene's truth have a publish_truth field
        truth = (Output(keys.SIM_TRUTH, SimTruth),) if getattr(self, "publish_truth", False) else ()
        return super().outputs() + truth


class SimSensorStep(Step):
    """A simulated sensor's step: ticks at its rate over the scene of the configuration.

    ``seed`` tells the sensors' random streams apart (each is the scene's seed plus its own).
    A subclass renders in ``capture``. Each frame is rendered ahead, in ``prepare`` once the
    previous one is out, and handed over when its tick comes: the simulator's rendering is not
    counted as delivery time, which a real camera does not have (its own transfer time is not
    modelled). The first frame, and one after a skipped tick, are rendered when due.
    """

    def __init__(self, spec: SimSensor, cfg: FusewatchConfig, seed: int) -> None:
        super().__init__()
        self.spec, self.rate_hz = spec, spec.rate_hz
        self.key = spec.key
        self.outputs = spec.outputs()
        self.scene = build_scene(cfg.sim)
        self.clock = CaptureClock(spec.jitter_ms, cfg.sim.seed + seed, scene_epoch_ns(cfg.sim))
        self._ready: tuple[int, list[Emit]] | None = None  # (tick, its messages), rendered ahead

    def capture(self, tick: int, stamp: int, t: float, ctx: Context) -> list[Emit]:
        """The messages of tick ``tick``, captured at ``stamp`` (scene time ``t``)."""
        raise NotImplementedError

    def _capture(self, tick: int, ctx: Context) -> list[Emit]:
        stamp, t = self.clock.stamp(ctx.tick_ns)
        return self.capture(tick, stamp, t, ctx)

    def skip(self, ctx: Context) -> bool:
        """Whether to skip this frame: a sensor that renders only while someone reads it."""
        return False

    def on_tick(self, tick: int, ctx: Context) -> list[Emit]:
        ready, self._ready = self._ready, None
        if self.skip(ctx):
            self.info["idle_frames"] = int(self.info.get("idle_frames", 0)) + 1
            return []
        out = ready[1] if ready is not None and ready[0] == tick else self._capture(tick, ctx)
        for e in out:
            e.stamp_ns = min(e.stamp_ns, ctx.now_ns)  # never stamped after it is handed over
        return out

    def prepare(self, tick: int, ctx: Context) -> None:
        if not self.skip(ctx):
            self._ready = (tick, self._capture(tick, ctx))
