"""Any rig's configuration on the simulated scene, every process in one, on one simulated clock.

Each configured process's own step (found through the registry, as the supervisor finds it)
runs on a test node; the sensors tick at their own rates, earliest first, and every message
they publish goes, through the wire codec, to each step that takes that key, as on the bus
(with no transport time). The people each frame gives are paired with the simulator's truth of
the same capture stamp and scored by ``score_frame``, the same scoring for every rig: by box in
the image the rig's people are found in, or on the ground for a rig without one (radar alone).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from schemas import Message, People, SimTruth
from service import keys
from service.config import FusewatchConfig
from service.config.kinds import build_step
from service.errors import FusewatchError
from service.evaluate.metrics import Score, score_frame
from service.runtime.testnode import START_S, TestNode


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
            if s.enabled and s.kind == tv.kind:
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


class RigRun:
    """Every process of ``cfg`` (all sensors simulated) as steps on one simulated clock."""

    def __init__(self, cfg: FusewatchConfig) -> None:
        self.cfg = cfg
        self.nodes: dict[str, TestNode] = {}
        for name in cfg.processes():
            step = build_step(name, cfg)
            assert step is not None, name
            self.nodes[name] = TestNode(step, name=name, robot=cfg.robot, now_s=START_S)
        for n in self.nodes.values():
            n.subscribed.add(keys.SIM_TRUTH)
        self.routes: dict[str, list[TestNode]] = {}
        for n in self.nodes.values():
            for key in n.core.inputs:
                self.routes.setdefault(key, []).append(n)
        self.sensors = [n for n in self.nodes.values() if n.core.ticker is not None]

    def run(self, seconds: float) -> Iterator[tuple[int, People, SimTruth | None]]:
        """(capture stamp, people, that capture's truth) for every people message over ``seconds``."""
        truths: dict[int, SimTruth] = {}
        for key, body, stamp in self.messages(seconds):
            if isinstance(body, SimTruth):
                truths[stamp] = body
                while len(truths) > 64:  # people come within a few frames of their capture
                    del truths[min(truths)]
            elif isinstance(body, People) and key == keys.PEOPLE:
                yield stamp, body, truths.get(stamp)

    def messages(self, seconds: float) -> Iterator[tuple[str, Message, int]]:
        """(key, message, capture stamp) of every message any step publishes over ``seconds``, in
        the order the bus would carry them."""
        end_ns = int((START_S + seconds) * 1e9)
        while self.sensors:
            sensor = min(self.sensors, key=lambda n: n.core.ticker.next_ns)  # type: ignore[union-attr]
            now_ns = sensor.core.ticker.next_ns  # type: ignore[union-attr]
            if now_ns >= end_ns:
                return
            for n in self.nodes.values():
                n.now_s = now_ns / 1e9
            queue: deque[tuple[str, Message, int]] = deque((e.key, e.body, e.stamp_ns) for e in sensor.tick())
            while queue:
                key, body, stamp = queue.popleft()
                yield key, body, stamp
                for n in self.routes.get(key, []):
                    queue.extend((e.key, e.body, e.stamp_ns) for e in n.feed(key, body, stamp))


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
    return score_frames(RigRun(rig).run(seconds), tv, int(START_S * 1e9), warmup_s, min_visible, speed_min_age_s)
