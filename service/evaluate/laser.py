"""Legs found in real laser scans against the leg_tracker recordings' annotations (their
SOURCE.md): the annotated leg centres of the `positive_*_extracted` files, and the empty rooms of
`negative_*` (every leg found there is false).

The annotations were made inside a box the author drew, so a leg found outside it may be a real,
unannotated one: precision is counted inside that box (the span of the file's annotated legs,
grown by BOX_MARGIN_M); recall over every annotated leg."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service.evaluate.counts import precision, recall
from service.laser.legs import legs, people_from_legs

MATCH_M = 0.2  # a found leg this close to an annotated one is it
BOX_MARGIN_M = 0.3


@dataclass
class LegScore:
    name: str
    scans: int
    annotated: int
    tp: int
    fp: int

    @property
    def precision(self) -> float:
        return precision(self.tp, self.fp)

    @property
    def recall(self) -> float:
        return recall(self.tp, self.annotated - self.tp)


def _scan_sets(npz: Path) -> list[tuple[np.ndarray, float, float]]:
    """(ranges [scans, beams], angle_min, increment) of every scan topic in one converted bag."""
    z = np.load(npz)
    topics = sorted({k[: -len("_ranges_m")] for k in z.files if k.endswith("_ranges_m")})
    return [(z[f"{t}_ranges_m"], float(z[f"{t}_angle_min"]), float(z[f"{t}_angle_increment"])) for t in topics]


def score_positive(npz: Path) -> LegScore:
    ann = [np.asarray(m["positions_xy_m"], float).reshape(-1, 2)
           for m in json.loads(npz.with_name(npz.name.replace("_scans.npz", "_leg_clusters.json")).read_text())["messages"]]
    ((ranges, a0, da),) = [s for s in _scan_sets(npz)]
    every = np.concatenate(ann)
    lo, hi = every.min(axis=0) - BOX_MARGIN_M, every.max(axis=0) + BOX_MARGIN_M
    tp = fp = 0
    for r, truth in zip(ranges, ann):  # the k-th annotation message belongs to the k-th scan
        found = legs(r, a0, da)
        used = np.zeros(len(truth), bool)
        for p in found[((found >= lo) & (found <= hi)).all(axis=1)]:
            d = np.linalg.norm(truth - p, axis=1) if len(truth) else np.zeros(0)
            k = int(np.argmin(d)) if len(d) else -1
            if k >= 0 and d[k] < MATCH_M and not used[k]:
                used[k] = True
                tp += 1
            else:
                fp += 1
    return LegScore(npz.name.removesuffix("_scans.npz"), len(ranges), len(every), tp, fp)


def score_negative(npz: Path) -> dict[str, float]:
    """Legs and people found per scan in rooms with nobody in them (all false)."""
    n = n_legs = n_people = 0
    for ranges, a0, da in _scan_sets(npz):
        for r in ranges:
            found = legs(r, a0, da)
            n, n_legs, n_people = n + 1, n_legs + len(found), n_people + len(people_from_legs(found))
    return {"scans": n, "false_legs_per_scan": n_legs / max(n, 1), "false_people_per_scan": n_people / max(n, 1)}


def evaluate(root: Path) -> dict[str, object]:
    pos = [score_positive(p) for p in sorted((root / "positive_extracted").glob("*_scans.npz"))]
    neg = [score_negative(p) for p in sorted((root / "negative").glob("*_scans.npz"))]
    tp, fp, ann = sum(s.tp for s in pos), sum(s.fp for s in pos), sum(s.annotated for s in pos)
    return {"files": [{"name": s.name, "scans": s.scans, "annotated_legs": s.annotated, "precision": round(s.precision, 3),
                       "recall": round(s.recall, 3)} for s in pos],
            "precision": round(precision(tp, fp), 3), "recall": round(recall(tp, ann - tp), 3), "annotated_legs": ann,
            "negative": neg}
