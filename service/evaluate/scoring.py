"""Scoring People against SimTruth: matches, precision / recall, attribute errors, id switches."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.optimize import linear_sum_assignment

from schemas import People, Person, SimTruth, TruthPerson
from service.detect.measurement.boxes import covered, iou_matrix
from service.evaluate.counts import precision, recall


@dataclass
class Score:
    tp: int = 0
    fp: int = 0
    fn: int = 0
    distance_err: list[float] = field(default_factory=list)
    position_err: list[float] = field(default_factory=list)  # on the ground, m
    temperature_err: list[float] = field(default_factory=list)
    speed_err: list[float] = field(default_factory=list)
    heading_err: list[float] = field(default_factory=list)
    # |radial velocity| against the truth's, seen from the base origin (where the rigs' radar sits),
    # for people alone and for those with someone within CLOSE_M (the ToF paper's known failure)
    radial_err_alone: list[float] = field(default_factory=list)
    radial_err_close: list[float] = field(default_factory=list)
    id_switches: int = 0
    track_seconds: float = 0.0
    partial: int = 0  # people in range less than half visible (not scored) ...
    partial_found: int = 0  # ... and of them, those a published person's box matches
    # people whose box a published person matches but who have no place: a planner or a fleet
    # cannot use them, so they count as missed
    unplaced: int = 0
    last_id: dict[int, int] = field(default_factory=dict)  # truth id -> the track id it had last (per scene)

    def add(self, other: Score) -> None:
        """Take in another scene's counts and errors (identities stay per scene)."""
        for f in fields(self):
            if f.name == "last_id":  # identities stay per scene
                continue
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            if isinstance(mine, list):
                mine.extend(theirs)
            else:
                setattr(self, f.name, mine + theirs)

    @property
    def precision(self) -> float:
        return precision(self.tp, self.fp)

    @property
    def recall(self) -> float:
        return recall(self.tp, self.fn)

    def summary(self) -> dict[str, float]:
        def med(v: list[float]) -> float:
            return float(np.median(np.abs(v))) if v else float("nan")

        return {
            "precision": round(self.precision, 4), "recall": round(self.recall, 4), "tp": self.tp, "fp": self.fp,
            "fn": self.fn, "distance_median_err_m": round(med(self.distance_err), 4),
            "position_median_err_m": round(med(self.position_err), 4),
            "temperature_median_err_c": round(med(self.temperature_err), 3),
            "speed_rms_err_mps": round(float(np.sqrt(np.mean(np.square(self.speed_err)))) if self.speed_err else float("nan"), 4),
            "heading_mean_err_rad": round(float(np.mean(np.abs(self.heading_err))) if self.heading_err else float("nan"), 4),
            "radial_velocity_err_alone_mps": round(med(self.radial_err_alone), 4),
            "radial_velocity_err_close_mps": round(med(self.radial_err_close), 4),
            "with_radial_velocity": round((len(self.radial_err_alone) + len(self.radial_err_close)) / max(self.tp, 1), 4),
            # the share of people found whose speed is scored: speed RMS is over these alone
            "with_speed": round(len(self.speed_err) / max(self.tp, 1), 4),
            "id_switches": self.id_switches, "track_seconds": round(self.track_seconds, 1),
            "id_switches_per_100_track_s": round(100 * self.id_switches / max(self.track_seconds, 1e-9), 3),
            "recall_less_than_half_visible": round(self.partial_found / self.partial, 4) if self.partial else float("nan"),
            "unplaced": self.unplaced,
        }


GROUND_GATE_M = 0.5  # on the ground, a published person this close to a true one is them
CLOSE_M = 0.6  # two people this near each other may take each other's radar velocity


def evaluated(p_truth: TruthPerson, min_d: float, max_d: float, min_visible: float, view: str | None = "rgbd") -> bool:
    return (p_truth.visible and p_truth.visible_fraction >= min_visible and min_d <= p_truth.distance_m <= max_d
            and (view is None or view in p_truth.boxes))


def score_frame(s: Score, people: People, truth: SimTruth, dt: float, min_d: float = 0.5, max_d: float = 6.0,
                min_visible: float = 0.8, iou_thr: float = 0.4, speed_min_age_s: float = 1.0,
                view: str | None = "rgbd") -> None:
    """Match published people to truth by box IoU in the truth's ``view`` image (None: by
    position on the ground, within GROUND_GATE_M, for a rig with no image). Truth people partly
    hidden or out of range are neither required nor counted against (a detection of them is not
    a false positive); those less than half visible are counted apart
    (``recall_less_than_half_visible``). Speed and heading are scored for tracks older than
    ``speed_min_age_s`` (0: a track's first second too)."""
    gts = [p for p in truth.people if p.visible and (view is None or view in p.boxes)]
    want = [evaluated(p, min_d, max_d, min_visible, view) for p in gts]
    dets = people.people
    pairs = _pairs(gts, dets, view, iou_thr)
    matched_g = {r for r, _ in pairs}
    matched_d = {c for _, c in pairs}
    partial = [i for i, g in enumerate(gts) if g.visible_fraction < 0.5 and evaluated(g, min_d, max_d, 0.0, view)]
    s.partial += len(partial)
    s.partial_found += sum(1 for i in partial if i in matched_g)
    for r, c in pairs:
        if want[r] and dets[c].position_m is None:
            s.unplaced += 1
            s.fn += 1
        elif want[r]:
            s.tp += 1
            s.track_seconds += dt
            _attributes(s, gts[r], dets[c], gts, speed_min_age_s)
    _identities(s, [g for i, g in enumerate(gts) if want[i]], dets)
    s.fn += sum(1 for i, w in enumerate(want) if w and i not in matched_g)
    if view is None:  # on the ground: someone out of view or range is neither right nor wrong
        unscored = [g for g in truth.people if not evaluated(g, min_d, max_d, min_visible, None)]
        s.fp += sum(1 for c, d in enumerate(dets) if c not in matched_d and not _near(d.position_m, unscored))
    else:
        s.fp += sum(1 for c in range(len(dets))
                    if c not in matched_d and not _on_unscored(dets[c].bbox, gts, want, view))


def _attributes(s: Score, g: TruthPerson, d: Person, gts: list[TruthPerson], speed_min_age_s: float) -> None:
    """A matched person's errors: distance, place, temperature, radial velocity, speed, heading."""
    if d.distance_m is not None:
        s.distance_err.append(d.distance_m - g.distance_m)
    if d.position_m is not None:
        s.position_err.append(math.dist(g.position_m[:2], d.position_m[:2]))
    if d.temperature_c is not None:
        s.temperature_err.append(d.temperature_c - g.temperature_c)
    if d.radial_velocity_mps is not None and math.hypot(*g.position_m[:2]) > 0:
        los = np.asarray(g.position_m[:2]) / math.hypot(*g.position_m[:2])
        err = abs(abs(d.radial_velocity_mps) - abs(float(np.dot(g.velocity_mps, los))))
        close = any(o.id != g.id and math.dist(o.position_m[:2], g.position_m[:2]) < CLOSE_M for o in gts)
        (s.radial_err_close if close else s.radial_err_alone).append(err)
    true_speed = math.hypot(*g.velocity_mps)
    if d.speed_mps is not None and d.age_s > speed_min_age_s:
        s.speed_err.append(d.speed_mps - true_speed)
        if true_speed > 0.5 and d.heading_rad is not None:
            off = d.heading_rad - math.atan2(g.velocity_mps[1], g.velocity_mps[0])
            s.heading_err.append(math.atan2(math.sin(off), math.cos(off)))


def _identities(s: Score, ground: list[TruthPerson], dets: list[Person]) -> None:
    """Identity is judged on the ground (3D MOT): where two people cross, their boxes overlap and
    an image-box match would swap for a frame even when the tracks do not. As CLEAR MOT counts
    switches (Bernardin and Stiefelhagen 2008, as py-motmetrics does): a person still within the
    gate of the track they had keeps it, and only the others are matched afresh, so two people
    side by side are not a switch each time their places' noise favours the other pairing."""
    placed = {d.id: d.position_m for d in dets if d.position_m is not None}
    free = []
    for g in ground:
        kept = placed.get(s.last_id.get(g.id, -1))
        if kept is not None and math.dist(g.position_m[:2], kept[:2]) <= GROUND_GATE_M:
            del placed[s.last_id[g.id]]
        else:
            free.append(g)
    if not free or not placed:
        return
    ids = list(placed)
    dist = np.array([[math.dist(g.position_m[:2], placed[i][:2]) for i in ids] for g in free])
    rows, cols = linear_sum_assignment(dist)
    for gi, pj in zip(rows, cols):
        if dist[gi, pj] > GROUND_GATE_M:
            continue
        g, tid = free[gi], ids[pj]
        prev = s.last_id.get(g.id)
        if prev is not None and prev != tid:
            s.id_switches += 1
        s.last_id[g.id] = tid


def _pairs(gts: list[TruthPerson], dets: list[Person], view: str | None, iou_thr: float) -> list[tuple[int, int]]:
    """(truth, detection) index pairs: the best overall assignment, by box overlap in ``view``
    or, with none, by distance on the ground."""
    if not gts or not dets:
        return []
    if view is not None:
        ov = iou_matrix(np.array([p.boxes[view] for p in gts]),
                        np.array([d.bbox if d.bbox is not None else (0.0, 0.0, 0.0, 0.0) for d in dets]))
        rows, cols = linear_sum_assignment(-ov)
        return [(int(r), int(c)) for r, c in zip(rows, cols) if ov[r, c] >= iou_thr]
    far = 1e6  # a person with no position matches no one
    dist = np.array([[math.dist(g.position_m[:2], d.position_m[:2]) if d.position_m is not None else far for d in dets]
                     for g in gts])
    rows, cols = linear_sum_assignment(dist)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if dist[r, c] <= GROUND_GATE_M]


def _near(xyz: tuple[float, float, float] | None, truths: list[TruthPerson]) -> bool:
    return xyz is not None and any(math.dist(g.position_m[:2], xyz[:2]) <= GROUND_GATE_M for g in truths)


def _on_unscored(box: tuple[float, float, float, float] | None, gts: list[TruthPerson], want: list[bool],
                 view: str) -> bool:
    """A detection mostly on a person who is not scored (partly hidden, out of range) is neither
    right nor wrong: its box is of the visible part, which the truth box may not match."""
    if box is None:
        return False
    return any(not wanted and covered(np.asarray(box), np.asarray(g.boxes[view])) >= 0.5 for g, wanted in zip(gts, want))
