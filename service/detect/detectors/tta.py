"""Weighted box fusion (Solovyev et al., 2021) of several views' detections, and test-time
augmentation with it: a detector run on an image and on its mirror image.

ensemble-boxes is the reference implementation; it needs numba and pandas, which a Raspberry Pi
should not carry to fuse a few boxes, so the algorithm is written here (one function).
"""

from __future__ import annotations

import numpy as np

from service.detect.detectors.detections import Detections, ImageDetector
from service.detect.measurement.boxes import iou_matrix

FUSE_IOU = 0.55  # boxes of two views overlapping this much are one person (WBF's usual threshold)


def fuse_boxes(views: list[Detections], iou: float = FUSE_IOU) -> Detections:
    """Weighted box fusion of several views' detections of one scene (the same image mirrored,
    or RGB, thermal and unified): boxes are taken best first, each joining the cluster whose fused
    box it overlaps most (at least ``iou``, one box per view) or starting one. A cluster's box is
    the score-weighted mean of its boxes, its score the sum of their scores over the number of
    views: a view that missed the person votes zero."""
    boxes = np.concatenate([v.boxes for v in views]).reshape(-1, 4)
    scores = np.concatenate([v.scores for v in views])
    view = np.concatenate([np.full(len(v), i) for i, v in enumerate(views)]).astype(int)
    fused: list[np.ndarray] = []  # per cluster: its fused box
    members: list[list[int]] = []
    for i in np.argsort(-scores, kind="stable"):
        if fused:
            ov = iou_matrix(boxes[i][None], np.array(fused))[0]
            ov[[any(view[j] == view[i] for j in m) for m in members]] = 0.0  # one box per view
            best = int(np.argmax(ov))
            if ov[best] >= iou:
                members[best].append(int(i))
                w = scores[members[best]]
                fused[best] = (w[:, None] * boxes[members[best]]).sum(axis=0) / max(float(w.sum()), 1e-9)
                continue
        members.append([int(i)])
        fused.append(boxes[i].astype(float))
    total = np.array([scores[m].sum() for m in members], float) / max(len(views), 1)
    return Detections(np.array(fused, float).reshape(-1, 4), total)


class FlipAveraged:
    """An ImageDetector that also looks at the mirror image and fuses the two views."""

    def __init__(self, detector: ImageDetector) -> None:
        self.detector = detector

    def detect(self, image: np.ndarray) -> Detections:
        seen = self.detector.detect(image)
        mirrored = self.detector.detect(np.ascontiguousarray(image[:, ::-1]))
        boxes = mirrored.boxes.copy()
        boxes[:, 0] = image.shape[1] - boxes[:, 0] - boxes[:, 2]  # back into the image's own columns
        return fuse_boxes([seen, Detections(boxes, mirrored.scores)])
