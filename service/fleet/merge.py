"""One person seen by several robots is one fleet person.

Each robot tracks people itself and places them in the map (its ``obstacles``). A robot's track
keeps the fleet person it was given while the robot keeps it; a new track joins the fleet person
nearest where that person is now (predicted by their velocity) within a gate in position and in
velocity, unless that person already has a track of the same robot (one robot does not see one
person twice). Two fleet people who were born apart (two robots that first saw one person from
far off, with their errors) become one when they stay within the gate for ``merge_after_s``; a
track that drifts more than twice the gate from the others of its person leaves it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

MAX_PREDICT_S = 0.5  # a sighting is moved by its velocity for at most this long
SPLIT_GATES = 2.0  # a track this many gates from the rest of its person's tracks leaves it


@dataclass
class Sighting:
    """One robot's track of one person, as its last message placed them (map frame)."""

    robot: str
    id: int
    xy: np.ndarray
    velocity: np.ndarray | None
    stamp_ns: int
    confidence: float = 1.0
    temperature_c: float | None = None

    def __post_init__(self) -> None:
        # the gates are a few two-vectors each, thousands of times a second: plain floats, not
        # numpy's calls on tiny arrays (3x faster, measured with bench fleet's traffic)
        self._x, self._y = float(self.xy[0]), float(self.xy[1])
        self._v = (float(self.velocity[0]), float(self.velocity[1])) if self.velocity is not None else None

    def at(self, stamp_ns: int) -> tuple[float, float]:
        """Where they are at ``stamp_ns``, by their velocity (for at most MAX_PREDICT_S)."""
        if self._v is None:
            return self._x, self._y
        dt = min(MAX_PREDICT_S, max(-MAX_PREDICT_S, (stamp_ns - self.stamp_ns) / 1e9))
        return self._x + self._v[0] * dt, self._y + self._v[1] * dt


@dataclass
class FleetTrack:
    id: int
    members: dict[tuple[str, int], Sighting] = field(default_factory=dict)

    def robots(self) -> set[str]:
        return {robot for robot, _ in self.members}

    def xy(self, stamp_ns: int, without: tuple[str, int] | None = None) -> np.ndarray | None:
        pts = [m.at(stamp_ns) for k, m in self.members.items() if k != without]
        return np.array([sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts)]) if pts else None

    def velocity(self, without: tuple[str, int] | None = None) -> np.ndarray | None:
        vs = [m._v for k, m in self.members.items() if k != without and m._v is not None]
        return np.array([sum(v[0] for v in vs) / len(vs), sum(v[1] for v in vs) / len(vs)]) if vs else None

    def last_ns(self) -> int:
        return max(m.stamp_ns for m in self.members.values())


class FleetMerger:
    def __init__(self, gate_m: float = 0.7, gate_mps: float = 1.0, merge_after_s: float = 0.3,
                 stale_after_s: float = 1.0) -> None:
        self.gate_m, self.gate_mps = gate_m, gate_mps
        self.merge_after_ns, self.stale_after_ns = int(merge_after_s * 1e9), int(stale_after_s * 1e9)
        self.tracks: dict[int, FleetTrack] = {}
        self._of: dict[tuple[str, int], int] = {}  # a robot's track -> its fleet person
        self._close_since: dict[tuple[int, int], int] = {}
        self._ids = itertools.count(1)

    def observe(self, robot: str, sightings: list[Sighting]) -> None:
        """A robot's whole view now: its tracks not in it are no longer seen by it."""
        now = {(robot, s.id) for s in sightings}
        for key in [k for k in self._of if k[0] == robot and k not in now]:
            self._leave(key)
        for s in sightings:
            key = (robot, s.id)
            fid = self._of.get(key)
            if fid is not None and self._fits(self.tracks[fid], s, without=key, gates=SPLIT_GATES):
                self.tracks[fid].members[key] = s
                continue
            if fid is not None:
                self._leave(key)
            self._join(key, s)

    def fleet_id(self, robot: str, track_id: int) -> int | None:
        """The fleet person a robot's track is part of."""
        return self._of.get((robot, track_id))

    def _fits(self, t: FleetTrack, s: Sighting, without: tuple[str, int] | None = None, gates: float = 1.0) -> bool:
        pts = [m.at(s.stamp_ns) for k, m in t.members.items() if k != without]
        if not pts:
            return True  # nobody else of this person to disagree with
        x, y = sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts)
        if math.hypot(x - s._x, y - s._y) > gates * self.gate_m:
            return False
        vs = [m._v for k, m in t.members.items() if k != without and m._v is not None]
        if not vs or s._v is None:
            return True
        vx, vy = sum(v[0] for v in vs) / len(vs), sum(v[1] for v in vs) / len(vs)
        return math.hypot(vx - s._v[0], vy - s._v[1]) <= gates * self.gate_mps

    def _join(self, key: tuple[str, int], s: Sighting) -> None:
        best, best_d = None, math.inf
        for t in self.tracks.values():
            if key[0] in t.robots() or not self._fits(t, s):
                continue
            xy = t.xy(s.stamp_ns)
            d = math.hypot(xy[0] - s._x, xy[1] - s._y) if xy is not None else math.inf
            if d < best_d:
                best, best_d = t, d
        if best is None:
            fid = next(self._ids)
            best = self.tracks[fid] = FleetTrack(fid)
        best.members[key] = s
        self._of[key] = best.id

    def _leave(self, key: tuple[str, int]) -> None:
        fid = self._of.pop(key)
        t = self.tracks[fid]
        t.members.pop(key, None)
        if not t.members:
            del self.tracks[fid]

    def people(self, now_ns: int) -> list[FleetTrack]:
        """The fleet's people now: tracks not heard of within ``stale_after_s`` dropped, and
        people who stayed within the gate of each other long enough merged."""
        for key in [k for k, fid in self._of.items() if now_ns - self.tracks[fid].members[k].stamp_ns > self.stale_after_ns]:
            self._leave(key)
        self._merge_close(now_ns)
        return sorted(self.tracks.values(), key=lambda t: t.id)

    def _may_merge(self, a: FleetTrack, b: FleetTrack) -> bool:
        """No robot in both (it tells its two people apart), and as fast the same way."""
        if a.robots() & b.robots():
            return False
        va, vb = a.velocity(), b.velocity()
        return va is None or vb is None or float(np.hypot(*(va - vb))) <= self.gate_mps

    def _merge_close(self, now_ns: int) -> None:
        ids = sorted(self.tracks)
        if len(ids) < 2:
            self._close_since.clear()
            return
        xy = np.array([self.tracks[i].xy(now_ns) for i in ids])
        d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        close = {(ids[a], ids[b]) for a, b in zip(*np.nonzero(np.triu(d <= self.gate_m, 1)))
                 if self._may_merge(self.tracks[ids[a]], self.tracks[ids[b]])}
        self._close_since = {pair: self._close_since.get(pair, now_ns) for pair in close}
        for (a, b), since in sorted(self._close_since.items()):
            if now_ns - since < self.merge_after_ns or a not in self.tracks or b not in self.tracks:
                continue
            if not self._may_merge(self.tracks[a], self.tracks[b]):
                continue
            for key, s in self.tracks.pop(b).members.items():  # into the older
                self.tracks[a].members[key] = s
                self._of[key] = a
        self._close_since = {p: t for p, t in self._close_since.items() if p[0] in self.tracks and p[1] in self.tracks}
