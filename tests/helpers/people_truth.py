"""People as a subscriber receives them, beside the simulator's truth of the same frame, scored."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np
import zenoh

from schemas import People, SimTruth, decode
from service.detect.boxes import iou_matrix
from tests.conftest import wait_for


class PeopleAndTruth:
    """Subscribes ``people`` and ``sim/truth`` of ROBOT on a session; pairs them by capture stamp."""

    def __init__(self, z: zenoh.Session, robot: str) -> None:
        self.people: dict[int, People] = {}
        self.truths: dict[int, SimTruth] = {}
        self.lock = threading.Lock()
        self.subs = [z.declare_subscriber(f"fusewatch/{robot}/people", self._on_people),
                     z.declare_subscriber(f"fusewatch/{robot}/sim/truth", self._on_truth)]

    def _on_people(self, s: zenoh.Sample) -> None:
        env = decode(s.payload.to_bytes(), People)
        with self.lock:
            self.people[env.header.stamp_ns] = env.body

    def _on_truth(self, s: zenoh.Sample) -> None:
        env = decode(s.payload.to_bytes(), SimTruth)
        with self.lock:
            self.truths[env.header.stamp_ns] = env.body

    def frames(self) -> list[tuple[People, SimTruth]]:
        with self.lock:
            return [(self.people[k], self.truths[k]) for k in sorted(self.people) if k in self.truths]

    def wait(self, frames: int, timeout: float) -> list[tuple[People, SimTruth]]:
        wait_for(lambda: sum(1 for p, _ in self.frames() if p.people) >= frames, timeout,
                 what=f"{frames} frames of people with their truth")
        return self.frames()


@dataclass
class Score:
    matched: int = 0
    total: int = 0
    distance_errors: list[float] = field(default_factory=list)
    temperature_errors: list[float] = field(default_factory=list)
    sources: set[str] = field(default_factory=set)

    @property
    def recall(self) -> float:
        return self.matched / max(self.total, 1)


def score(frames: list[tuple[People, SimTruth]], max_distance_m: float = 6.0, view: str = "rgbd") -> Score:
    """Every clearly visible person of the truth (80 % unoccluded, in range, in VIEW's image) against
    the detection that overlaps it most (IoU >= 0.4)."""
    out = Score()
    for p, t in frames:
        gts = [g for g in t.people if g.visible and g.visible_fraction > 0.8 and g.distance_m < max_distance_m
               and view in g.boxes]
        out.total += len(gts)
        if not gts or not p.people:
            continue
        ov = iou_matrix(np.array([g.boxes[view] for g in gts]),
                        np.array([d.bbox if d.bbox is not None else (0.0, 0.0, 0.0, 0.0) for d in p.people]))
        for i, g in enumerate(gts):
            j = int(np.argmax(ov[i]))
            if ov[i, j] < 0.4:
                continue
            out.matched += 1
            d = p.people[j]
            out.sources |= set(d.sources)
            if d.distance_m is not None:
                out.distance_errors.append(abs(d.distance_m - g.distance_m))
            if d.temperature_c is not None:
                out.temperature_errors.append(abs(d.temperature_c - g.temperature_c))
    return out
