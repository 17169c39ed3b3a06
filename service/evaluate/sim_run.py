"""The whole sensing chain on the simulated scene, in one process and in simulated time.

The simulated drivers' steps make the frames, the fusion worker's step fuses them, the radar
worker's step turns cubes into targets and the detection worker's step finds people: the very
objects the live processes run, called here on a simulated clock (the thermal camera at its own
rate, so the RGB-D / thermal skew is as in the live system). Used by the tests, the benchmarks
and ``fusewatch eval --sim``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from drivers.sim.radar import SimRadar
from drivers.sim.rgbd import SimRGBD
from drivers.sim.thermal import SimThermal
from schemas import FusedFrame, Header, Message, People, RadarTargets, SimTruth
from service import keys
from service.config import DetectWorker, FusewatchConfig, FusionWorker, RadarWorker, SimScene, Workers
from service.detect.worker import DetectStep
from service.evaluate.metrics import Score, score_frame
from service.fusion.worker import FusionStep, resolve_calibration
from service.radar.worker import RadarStep
from service.runtime import Context, Emit, Step

EPOCH_NS = 1_000_000_000  # scene time zero on the simulated clock


@dataclass
class SimStep:
    t: float
    stamp_ns: int
    fused: FusedFrame
    truth: SimTruth
    people: People | None = None


def deliver(step: Step, key: str, body: Message, stamp_ns: int, stages: dict[str, int] | None = None) -> list[Emit]:
    """Hand one message to a step as the runner would, at simulated time ``stamp_ns``."""
    return step.on_message(key, Header(stamp_ns=stamp_ns, stages=stages or {}), body, Context(now_ns=stamp_ns))


def tick(step: Step, k: int, stamp_ns: int, wanted: bool = True) -> list[Emit]:
    return step.on_tick(k, Context(now_ns=stamp_ns, tick_ns=stamp_ns, wanted=lambda _key: wanted))


def _only(emits: list[Emit], key: str) -> Message:
    return next(e.body for e in emits if e.key == key)


class SimChain:
    def __init__(self, scene: SimScene, rgb_hz: float = 30.0, thermal_hz: float = 8.7, radar: bool = False,
                 form: str = "gray:0.3") -> None:
        self.cfg = FusewatchConfig(sim=scene.model_copy(update={"epoch_ns": EPOCH_NS}),
                                   workers=Workers(fusion=FusionWorker(unified=form)))
        self.rgbd = SimRGBD(name="rgbd0", rate_hz=rgb_hz, jitter_ms=0.0).step(self.cfg)
        self.thermal = SimThermal(name="thermal0", rate_hz=thermal_hz, jitter_ms=0.0).step(self.cfg)
        self.fusion = FusionStep(self.cfg.workers.fusion, resolve_calibration(self.cfg))
        self.radar = radar
        self.radar_sensor = SimRadar(name="radar0", jitter_ms=0.0).step(self.cfg) if radar else None
        self.radar_worker = RadarStep(RadarWorker(rdmap_every=0))
        self.scene = self.rgbd.scene  # type: ignore[attr-defined]
        self.rgb_hz, self.thermal_hz = rgb_hz, thermal_hz
        self._thermal_tick = -1

    def stamp_ns(self, t: float) -> int:
        return EPOCH_NS + round(t * 1e9)

    def _thermal_up_to(self, t: float) -> None:
        """Deliver the thermal frames captured by scene time t (the camera ticks at its own rate)."""
        k = int(t * self.thermal_hz + 1e-9)
        if k != self._thermal_tick:
            self._thermal_tick = k
            stamp = self.stamp_ns(k / self.thermal_hz)
            frame = _only(tick(self.thermal, k, stamp), keys.raw("thermal", "thermal0"))
            deliver(self.fusion, keys.raw("thermal", "thermal0"), frame, stamp)

    def frame(self, k: int, with_truth: bool = True) -> SimStep:
        t = k / self.rgb_hz
        stamp = self.stamp_ns(t)
        self._thermal_up_to(t)
        out = tick(self.rgbd, k, stamp, wanted=with_truth)
        fused = _only(deliver(self.fusion, keys.raw("rgbd", "rgbd0"), _only(out, keys.raw("rgbd", "rgbd0")), stamp),
                      keys.fused("rgbd0"))
        truth = _only(out, keys.SIM_TRUTH) if with_truth else SimTruth(people=[])
        assert isinstance(fused, FusedFrame) and isinstance(truth, SimTruth)
        return SimStep(t, stamp, fused, truth)

    def radar_targets(self, t: float) -> RadarTargets:
        assert self.radar_sensor is not None
        stamp = self.stamp_ns(t)
        cube = _only(tick(self.radar_sensor, 0, stamp), keys.raw("radar", "radar0"))
        targets = _only(deliver(self.radar_worker, keys.raw("radar", "radar0"), cube, stamp), keys.RADAR_TARGETS)
        assert isinstance(targets, RadarTargets)
        return targets

    def run(self, detect: DetectStep, frames: int, start: int = 0) -> Iterator[SimStep]:
        for k in range(start, start + frames):
            step = self.frame(k)
            if self.radar:
                deliver(detect, keys.RADAR_TARGETS, self.radar_targets(step.t), step.stamp_ns)
            people = _only(deliver(detect, keys.fused("rgbd0"), step.fused, step.stamp_ns), keys.PEOPLE)
            assert isinstance(people, People)
            step.people = people
            yield step


def detect_step(**overrides: Any) -> DetectStep:
    """The detection worker's step as the default configuration builds it (no laser), with
    ``overrides`` of its [workers.detect] section."""
    dc = DetectWorker(**{"laser": None, **overrides})
    return DetectStep(dc, "rgbd0", "thermal0")


def score_scene(scene: SimScene, frames: int, score: Score | None = None, warmup_s: float = 0.5,
                min_visible: float = 0.8, speed_min_age_s: float = 1.0, **overrides: Any) -> Score:
    """Every frame's people scored against the truth of that frame (tracks are born during the
    first ``warmup_s``); identities are per scene. ``min_visible`` and ``speed_min_age_s`` as in
    ``score_frame``; ``overrides`` go to [workers.detect]."""
    chain = SimChain(scene)
    s = score or Score()
    s._last_id.clear()
    for step in chain.run(detect_step(**overrides), frames):
        if step.t >= warmup_s and step.people is not None:
            score_frame(s, step.people, step.truth, 1 / chain.rgb_hz, min_visible=min_visible,
                        speed_min_age_s=speed_min_age_s)
    return s
