"""Tracks as the people a subscriber gets: which are published this frame, and each one's record
(place, velocity, the short median of its temperature readings, sources, what was stale)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from schemas import Person
from schemas.messages import box4, vec3
from service.detect.measurement.boxes import covered
from service.detect.tracking.tracker import Track

PUBLISH_COAST_S = 0.2  # a track missed for less than this is still published
HIDDEN_COVER = 0.8  # ... unless someone nearer, seen this frame, covers this much of its box
TEMPERATURE_READINGS = 7  # a person's temperature is the median of their last readings ...
TEMPERATURE_MEMORY_NS = 500_000_000  # ... of the last half second: one the camera no longer sees has none


class PeopleRecords:
    """Keeps each track's last temperature readings, for the median its record publishes."""

    def __init__(self) -> None:
        self.temps: dict[int, list[tuple[int, float]]] = {}  # per track: (stamp, reading) of the last few

    def forget_all_but(self, live: Iterable[int]) -> None:
        keep = set(live)
        for tid in list(self.temps):
            if tid not in keep:
                del self.temps[tid]

    def person(self, t: Track, stamp_ns: int, stale: list[str], boxes: bool = True) -> Person:
        m = t.last
        assert m is not None
        vel = t.velocity_at(stamp_ns)
        if vel is not None and not np.isfinite(vel).all():
            vel = None  # never a NaN on the wire: no velocity is said instead
        speed = float(np.hypot(*vel)) if vel is not None else None
        return Person(
            id=t.id, stamp_ns=stamp_ns, bbox=box4(t.box) if boxes else None, confidence=float(min(max(m.score, 0.0), 1.0)),
            sources=sorted(set(m.sources)), distance_m=m.distance_m,
            position_m=_position(t),
            temperature_c=self._temperature(t, stamp_ns), temperature_pixels=m.temperature_pixels,
            velocity_mps=(float(vel[0]), float(vel[1])) if vel is not None else None, speed_mps=speed,
            heading_rad=float(math.atan2(vel[1], vel[0])) if vel is not None else None,
            image_velocity_pxps=(float(t.image_velocity[0]), float(t.image_velocity[1])) if boxes else None,
            radial_velocity_mps=m.radar_velocity_mps,
            age_s=max(0.0, (stamp_ns - t.first_ns) / 1e9), degraded=sorted(set(stale) | set(m.degraded)),
        )

    def _temperature(self, t: Track, stamp_ns: int) -> float | None:
        """A short median of the last readings: one frame's glint does not move it."""
        assert t.last is not None
        hist = self.temps.setdefault(t.id, [])
        if t.last.temperature_c is not None and t.time_since_update_s == 0.0:
            hist.append((stamp_ns, t.last.temperature_c))
            del hist[:-TEMPERATURE_READINGS]
        recent = sorted(c for s, c in hist if stamp_ns - s <= TEMPERATURE_MEMORY_NS)
        return float(recent[len(recent) // 2]) if recent else None


def _position(t: Track) -> tuple[float, float, float] | None:
    m = t.last
    assert m is not None
    position = m.position_m
    if position is not None and t.speed_kf is not None and m.position_sigma_m is not None:
        # a coarse place (a radar's angles, a laser on swinging legs): the steadier filter's,
        # which has averaged the readings' scatter away
        position = np.array([t.speed_kf.position[0], t.speed_kf.position[1], position[2]])
    elif position is not None and t.kf is not None and (t.time_since_update_s > 0 or m.position_reading is not None):
        # missed this frame, or placed by a reading slower than the frames: where the filter
        # says the person is now, not where they were
        position = np.array([t.kf.position[0], t.kf.position[1], position[2]])
    return vec3(position) if position is not None else None


def published(tracks: list[Track]) -> list[Track]:
    """Tracks seen this frame, and those missed for a moment (a detector blinks) unless they are
    hidden behind someone seen this frame: publishing both there would put a person where the
    sensors see none."""
    seen = [t for t in tracks if t.time_since_update_s == 0.0]
    out = []
    for t in tracks:
        if t.time_since_update_s == 0.0:
            out.append(t)
        elif t.time_since_update_s <= PUBLISH_COAST_S and not any(_hides(s, t) for s in seen):
            out.append(t)
    return out


def published_radar_only(tracks: list[Track]) -> list[Track]:
    """A person who stands still leaves a Doppler radar's point cloud: a track held where its
    person stood is published for as long as it lives (as TI's gtrack does); one lost while
    walking has left the field of view or is hidden, and goes as usual."""
    return [t for t in tracks if t.time_since_update_s <= PUBLISH_COAST_S or t.still]


def _hides(front: Track, back: Track) -> bool:
    """Whether ``front`` (seen) hides ``back`` (missed): nearer the camera, covering their box."""
    if front.last is None or back.last is None or front.last.distance_m is None or back.last.distance_m is None:
        return False
    return front.last.distance_m < back.last.distance_m and covered(back.box, front.box) >= HIDDEN_COVER
