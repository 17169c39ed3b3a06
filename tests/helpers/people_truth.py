"""People as a subscriber receives them, beside the simulator's truth of the same frame, scored."""

from __future__ import annotations

from dataclasses import dataclass, field

from schemas import People, SimTruth
from service.evaluate.live import PeopleWithTruth
from service.evaluate.scoring import Score, score_frame
from tests.conftest import wait_for


class PeopleAndTruth(PeopleWithTruth):
    """``people`` and ``sim/truth`` of a robot on a session, paired by capture stamp."""

    def wait(self, frames: int, timeout: float) -> list[tuple[People, SimTruth]]:
        wait_for(lambda: sum(1 for p, _ in self.frames() if p.people) >= frames, timeout,
                 what=f"{frames} frames of people with their truth")
        return self.frames()


def score(frames: list[tuple[People, SimTruth]], max_distance_m: float = 6.0, view: str | None = "rgbd",
          min_visible: float = 0.8, speed_min_age_s: float = 1.0) -> Scored:
    """The frames a subscriber received, scored by the service's own scoring (score_frame, as
    `eval --sim` scores every rig): every person at least ``min_visible`` visible within range in
    VIEW's image, matched by box (None: on the ground); speed of tracks ``speed_min_age_s`` old."""
    out = Scored()
    for p, t in frames:
        score_frame(out, p, t, 0.0, max_d=max_distance_m, min_visible=min_visible, view=view,  # no track time
                    speed_min_age_s=speed_min_age_s)
        for d in p.people:
            out.sources |= set(d.sources)
    return out


@dataclass
class Scored(Score):
    sources: set[str] = field(default_factory=set)  # of every person published

    @property
    def distance_errors(self) -> list[float]:
        return [abs(e) for e in self.distance_err]

    @property
    def temperature_errors(self) -> list[float]:
        return [abs(e) for e in self.temperature_err]
