"""A person detector on a 360° panorama: overlapping tiles around it (the last wraps across the
0/360 seam), so a person standing on the seam is found whole, and a detector made for ordinary
photos sees people at a size it knows. Tiles are twice as wide as the panorama is high, and two
are stacked into one square input, so one inference covers two tiles. Boxes come back in
panorama pixels, each centre in [0, width); the duplicates tiles overlap in are merged with an
IoU that wraps too."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from service.detect.detectors.detections import Detections

TILE_ASPECT = 2.0  # tile width / panorama height
OVERLAP = 0.25
INSIDE = 0.8  # a box this much inside a better one is a part of the same person (a tile's cut view)


def wrapped_overlap(a: np.ndarray, b: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """IoU, and intersection over the smaller box, of xywh box a [4] against b [N, 4] on a
    cylinder ``width`` around."""
    ca, cb = a[0] + a[2] / 2, b[:, 0] + b[:, 2] / 2
    dx = np.abs(np.mod(cb - ca + width / 2, width) - width / 2)  # centre distance the short way round
    ix = np.clip((a[2] + b[:, 2]) / 2 - dx, 0, np.minimum(a[2], b[:, 2]))
    iy = np.clip(np.minimum(a[1] + a[3], b[:, 1] + b[:, 3]) - np.maximum(a[1], b[:, 1]), 0, None)
    inter = ix * iy
    areas = a[2] * a[3], b[:, 2] * b[:, 3]
    return (np.asarray(inter / np.maximum(areas[0] + areas[1] - inter, 1e-9)),
            np.asarray(inter / np.maximum(np.minimum(areas[0], areas[1]), 1e-9)))


def detect_panorama(detect: Callable[[np.ndarray], Detections], image: np.ndarray, nms_iou: float = 0.45) -> Detections:
    h, w = image.shape[:2]
    tile = min(int(TILE_ASPECT * h), w)
    step = max(int(tile * (1 - OVERLAP)), 1)
    ring = np.concatenate([image, image[:, :tile]], axis=1)  # wraps: the tile at the end reads the start
    starts = list(range(0, w, step))
    stack = max(1, min(int(round(tile / h)), len(starts)))  # tiles per (square) input
    boxes, scores = [], []
    for i in range(0, len(starts), stack):
        group = starts[i:i + stack]
        d = detect(np.concatenate([ring[:, x0:x0 + tile] for x0 in group], axis=0))
        if not len(d):
            continue
        cy = d.boxes[:, 1] + d.boxes[:, 3] / 2
        row = np.clip((cy // h).astype(int), 0, len(group) - 1)  # which tile of the stack each box is in
        b = d.boxes.copy()
        b[:, 1] -= row * h
        inside = (b[:, 1] > -0.25 * b[:, 3]) & (b[:, 1] + b[:, 3] < h + 0.25 * b[:, 3])  # not across two tiles
        b[:, 3] = np.minimum(b[:, 1] + b[:, 3], h) - np.maximum(b[:, 1], 0)
        b[:, 1] = np.maximum(b[:, 1], 0)
        b[:, 0] += np.asarray(group)[row]
        b[:, 0] = np.mod(b[:, 0] + b[:, 2] / 2, w) - b[:, 2] / 2  # centre into [0, w)
        boxes.append(b[inside])
        scores.append(d.scores[inside])
    if not boxes:
        return Detections.empty()
    all_boxes, all_scores = np.concatenate(boxes), np.concatenate(scores)
    keep: list[int] = []
    for i in np.argsort(-all_scores):  # greedy NMS over a few dozen boxes
        if keep:
            iou, inside = wrapped_overlap(all_boxes[i], all_boxes[keep], w)
            if (iou >= nms_iou).any() or (inside >= INSIDE).any():
                continue
        keep.append(int(i))
    return Detections(all_boxes[keep], all_scores[keep])


def bearing_of_box(box: tuple[float, float, float, float] | np.ndarray, bearing_rad: np.ndarray) -> float:
    """The bearing of a box's centre column in a panorama with these column bearings."""
    cols = bearing_rad.shape[0]
    step = 2 * np.pi / cols
    return float(np.mod(float(bearing_rad[0]) + (box[0] + box[2] / 2) * step, 2 * np.pi))
