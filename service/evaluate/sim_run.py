"""The default sensing chain on the simulated scene, as a graph on one simulated clock.

The simulated RGB-D and thermal cameras (and the radar, when asked), the fusion worker, the radar
worker and the detection worker: the configuration ``fusewatch run`` would run (with no laser and
no capture jitter), its graph run by the one in-process runner (service/runtime/graph_run.py), so
every message goes through the codec and each step's core as in production. Used by the tests,
the benchmarks and ``fusewatch eval --sim``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from schemas import FusedFrame, People, SimTruth
from service import keys
from service.config import FusewatchConfig, SimScene
from service.config.kinds import build_step
from service.evaluate.scoring import Score, score_frame
from service.runtime.graph_run import GraphRun
from service.runtime.step import Step
from service.runtime.testnode import START_S

RGBD, THERMAL, RADAR, LASER = "rgbd0", "thermal0", "radar0", "laser0"


@dataclass
class SimFrame:
    """One RGB-D capture of the chain: its scene time, stamp, fused frame, truth and people."""

    t: float
    stamp_ns: int
    fused: FusedFrame
    truth: SimTruth
    people: People | None = None


def chain_config(scene: SimScene, rgb_hz: float = 30.0, thermal_hz: float = 8.7, radar: bool = False,
                 form: str = "gray:0.3", detect: dict[str, Any] | None = None, laser: bool = False) -> FusewatchConfig:
    """The chain's configuration: ``detect`` holds overrides of [workers.detect] (None: no
    detection worker, fused frames only), ``laser`` adds the simulated laser for it to read; the
    scene's clock is the runner's."""
    sensors: list[dict[str, Any]] = [{"kind": "sim_rgbd", "name": RGBD, "rate_hz": rgb_hz, "jitter_ms": 0.0},
                                     {"kind": "sim_thermal", "name": THERMAL, "rate_hz": thermal_hz, "jitter_ms": 0.0}]
    if radar:
        sensors.append({"kind": "sim_radar", "name": RADAR, "jitter_ms": 0.0})
    if laser:
        sensors.append({"kind": "sim_laser", "name": LASER, "jitter_ms": 0.0})
    return FusewatchConfig.model_validate({
        "sim": {**scene.model_dump(), "epoch_ns": round(START_S * 1e9)},
        "sensors": sensors,
        "workers": {"fusion": {"unified": form}, "radar": {"enabled": radar, "rdmap_every": 0},
                    "detect": {"enabled": detect is not None, "laser": LASER if laser else None, "radar_targets": radar,
                               **(detect or {})}},
    })


class SimChain:
    """The chain of ``chain_config``; ``frames`` runs it."""

    def __init__(self, scene: SimScene, rgb_hz: float = 30.0, thermal_hz: float = 8.7, radar: bool = False,
                 form: str = "gray:0.3", detect: dict[str, Any] | None = None) -> None:
        self.cfg = chain_config(scene, rgb_hz, thermal_hz, radar, form, detect)
        self.run = GraphRun(self.cfg)
        self.rgb_hz = rgb_hz
        self.scene = self.run.step(RGBD).scene  # type: ignore[attr-defined]
        self.detects = detect is not None

    def frames(self, n: int) -> Iterator[SimFrame]:
        """The next ``n`` RGB-D captures, each with its fused frame, truth and (with a detection
        worker) the people published for it."""
        fused: dict[int, FusedFrame] = {}
        truths: dict[int, SimTruth] = {}
        ticker = self.run.nodes[RGBD].core.ticker
        assert ticker is not None
        # the clock stops half a period after the n-th capture from here: between two
        end_ns = ticker.next_ns + (n - 0.5) * ticker.period_ns
        for key, body, stamp in self.run.messages((end_ns - self.run.until_ns) / 1e9):
            if isinstance(body, SimTruth):
                truths[stamp] = body
            elif isinstance(body, FusedFrame) and key == keys.fused(RGBD):
                if not self.detects:
                    yield self._frame(stamp, body, truths.pop(stamp))
                else:
                    fused[stamp] = body
            elif isinstance(body, People) and key == keys.PEOPLE:
                yield self._frame(stamp, fused.pop(stamp), truths.pop(stamp), body)

    def frame(self, k: int) -> SimFrame:
        """Capture ``k`` (the ones before it run too: the scene and the tracks have a past)."""
        ticker = self.run.nodes[RGBD].core.ticker
        assert ticker is not None
        if k < ticker.tick:
            raise ValueError(f"capture {k} is past: the chain is at capture {ticker.tick}")
        *_, last = self.frames(k + 1 - ticker.tick)
        return last

    def _frame(self, stamp: int, fused: FusedFrame, truth: SimTruth, people: People | None = None) -> SimFrame:
        return SimFrame((stamp - START_S * 1e9) / 1e9, stamp, fused, truth, people)


def detect_step(laser: bool = False, **overrides: Any) -> Step:
    """The detection worker's step as the chain's configuration builds it (with the laser when
    asked), with ``overrides`` of its [workers.detect] section: for tests that call its pipeline
    directly."""
    step = build_step("detect", chain_config(SimScene(), detect=overrides, laser=laser))
    assert step is not None
    return step


def score_scene(scene: SimScene, frames: int, score: Score | None = None, warmup_s: float = 0.5,
                min_visible: float = 0.8, speed_min_age_s: float = 1.0, **overrides: Any) -> Score:
    """Every frame's people scored against the truth of that frame (tracks are born during the
    first ``warmup_s``); identities are per scene, the counts go into ``score`` when given.
    ``min_visible`` and ``speed_min_age_s`` as in ``score_frame``; ``overrides`` go to
    [workers.detect]."""
    chain = SimChain(scene, detect=overrides)
    s = Score()
    for f in chain.frames(frames):
        if f.t >= warmup_s and f.people is not None:
            score_frame(s, f.people, f.truth, 1 / chain.rgb_hz, min_visible=min_visible, speed_min_age_s=speed_min_age_s)
    if score is None:
        return s
    score.add(s)
    return score
