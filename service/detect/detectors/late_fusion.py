"""Late fusion: merge the detections of two detectors so a person seen by either is kept.

Boxes that overlap (IoU >= iou) are one person: the fused score is the probabilistic OR of the
two scores, the box their score-weighted mean. Unmatched boxes keep their own score.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from service.detect.detectors.detections import Detections
from service.detect.measurement.boxes import iou_matrix

Merged = tuple[np.ndarray, float, list[str], int, int]
# Two views' boxes overlapping this much are one person. On LLVIP's 33 pairs cross-validated by
# blocks of consecutive frames (eval --cv 5), 0.3 against 0.45: F1 0.813 against 0.800, every
# block choosing 0.3 (docs/PERFORMANCE.md); the two views' boxes of one person differ more than
# one detector's boxes of one person do.
MATCH_IOU = 0.3


def merge(a: Detections, b: Detections, names: tuple[str, str], iou: float = MATCH_IOU) -> list[Merged]:
    """Merged detections as (box, score, sources, index in a or -1, index in b or -1)."""
    out: list[Merged] = []
    used_a: set[int] = set()
    used_b: set[int] = set()
    if len(a) and len(b):
        ov = iou_matrix(a.boxes, b.boxes)
        rows, cols = linear_sum_assignment(-ov)
        for r, c in zip(rows, cols, strict=True):
            i, j = int(r), int(c)
            if ov[i, j] < iou:
                continue
            sa, sb = float(a.scores[i]), float(b.scores[j])
            box = (a.boxes[i] * sa + b.boxes[j] * sb) / (sa + sb)
            out.append((box, 1.0 - (1.0 - sa) * (1.0 - sb), [names[0], names[1]], i, j))
            used_a.add(i)
            used_b.add(j)
    for i in range(len(a)):
        if i not in used_a:
            out.append((a.boxes[i], float(a.scores[i]), [names[0]], i, -1))
    for j in range(len(b)):
        if j not in used_b:
            out.append((b.boxes[j], float(b.scores[j]), [names[1]], -1, j))
    return out
