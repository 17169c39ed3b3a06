"""Any rig's configuration on the simulated scene, its graph on one simulated clock
(service/runtime/graph_run.py), scored against the truth.

The people each frame gives are paired with the simulator's truth of the same capture stamp and
scored by ``score_frame``, the same scoring for every rig: by box in the image the rig's people
are found in, or on the ground for a rig without one (radar alone).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from schemas import People, SimTruth
from service import keys
from service.config import FusewatchConfig
from service.errors import FusewatchError
from service.evaluate.scoring import Score, score_frame
from service.runtime.graph_run import GraphRun
from service.runtime.testnode import START_S


@dataclass(frozen=True)
class TruthView:
    """Where a rig's truth comes from and how it is scored: the simulated sensor that publishes
    it, the truth's box view (None: on the ground) and the range people are scored within."""

    kind: str
    view: str | None
    max_distance_m: float


# Best first: the image people are found in, else the radar's ground.
TRUTH_VIEWS = (TruthView("sim_rgbd", "rgbd", 6.0), TruthView("sim_tof", "tof", 4.5), TruthView("sim_radar", None, 4.5))


def truth_view(cfg: FusewatchConfig) -> tuple[str, TruthView]:
    """The sensor that publishes the truth a rig is scored against, and how."""
    for tv in TRUTH_VIEWS:
        for s in cfg.sensors:
            if s.enabled and tv.kind in (s.kind, s.emulates):
                return s.name, tv
    raise FusewatchError(f"no simulated {', '.join(t.kind for t in TRUTH_VIEWS)} sensor in the configuration: "
                         "a rig is scored on the simulated scene's truth")


def on_scene(cfg: FusewatchConfig, seed: int, truth_from: str | None = None) -> FusewatchConfig:
    """The rig on a scene seed and the nodes' clock (every sensor simulated), with sensor
    ``truth_from`` publishing the truth."""
    real = [s.name for s in cfg.sensors if s.enabled and not s.simulated]
    if real:
        raise FusewatchError(f"{', '.join(real)}: not a simulated sensor; a rig is scored on the simulated scene")
    raw: dict[str, Any] = cfg.model_dump()
    raw["sim"].update(epoch_ns=int(START_S * 1e9), seed=seed)
    for s in raw["sensors"]:
        if s["name"] == truth_from:
            s["publish_truth"] = True
    return FusewatchConfig.model_validate(raw)


def simulated(cfg: FusewatchConfig, seed: int) -> FusewatchConfig:
    """The rig on a scene seed and the nodes' clock, with the truth published by its scoring sensor."""
    return on_scene(cfg, seed, truth_view(cfg)[0])


def people_with_truth(run: GraphRun, seconds: float) -> Iterator[tuple[int, People, SimTruth | None]]:
    """(capture stamp, people, that capture's truth) for every people message over ``seconds``."""
    truths: dict[int, SimTruth] = {}
    for key, body, stamp in run.messages(seconds):
        if isinstance(body, SimTruth):
            truths[stamp] = body
            while len(truths) > 64:  # people come within a few frames of their capture
                del truths[min(truths)]
        elif isinstance(body, People) and key == keys.PEOPLE:
            yield stamp, body, truths.get(stamp)


def score_frames(frames: Iterable[tuple[int, People, SimTruth | None]], tv: TruthView, start_ns: int,
                 warmup_s: float = 1.0, min_visible: float = 0.5, speed_min_age_s: float = 1.0) -> Score:
    """The scoring of every rig, in one process or through real ones: each people message with
    its capture's truth, every person at least ``min_visible`` visible within the rig's range,
    from ``warmup_s`` after the scene's start (``start_ns``) on, while tracks form."""
    s = Score()
    last: int | None = None
    for stamp, people, truth in frames:
        if truth is None or stamp < start_ns + warmup_s * 1e9:
            continue
        dt = (stamp - last) / 1e9 if last is not None else 0.0
        last = stamp
        score_frame(s, people, truth, dt, max_d=tv.max_distance_m, min_visible=min_visible,
                    speed_min_age_s=speed_min_age_s, view=tv.view)
    return s


def score_rig(cfg: FusewatchConfig, seed: int, seconds: float, warmup_s: float = 1.0, min_visible: float = 0.5,
              speed_min_age_s: float = 1.0) -> Score:
    """One scene of a rig, every process's step on one clock, scored against its truth."""
    rig = simulated(cfg, seed)
    _, tv = truth_view(rig)
    return score_frames(people_with_truth(GraphRun(rig), seconds), tv, int(START_S * 1e9), warmup_s, min_visible,
                        speed_min_age_s)
