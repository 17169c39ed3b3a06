"""An OAK's outputs as fusewatch's: its detections (normalised corners over the whole colour
frame) as boxes in colour pixels, people only; its calibration's 3x3 matrix as intrinsics."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from schemas.messages import Intrinsics


def person_boxes(rows: Iterable[tuple[float, float, float, float, int, float]], person_label: int,
                 size: tuple[int, int]) -> np.ndarray:
    """(xmin, ymin, xmax, ymax normalised, label, confidence) rows -> float32 [N, 5] x, y, w, h, score
    in pixels of a frame of SIZE (w, h), for the rows of the person label."""
    w, h = size
    people = [r for r in rows if r[4] == person_label]
    out = np.zeros((len(people), 5), np.float32)
    for i, (x0, y0, x1, y1, _, score) in enumerate(people):
        x0, x1 = np.clip([x0, x1], 0.0, 1.0) * w
        y0, y1 = np.clip([y0, y1], 0.0, 1.0) * h
        out[i] = (x0, y0, x1 - x0, y1 - y0, score)
    return out


def intrinsics_of(matrix: Sequence[Sequence[float]]) -> Intrinsics:
    return Intrinsics(fx=float(matrix[0][0]), fy=float(matrix[1][1]), cx=float(matrix[0][2]), cy=float(matrix[1][2]))
