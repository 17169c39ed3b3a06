"""People from depth alone, no weights: upright, person-sized clusters of pixels above the floor
(the tof-radar rig's detector). No background model: a person who never moves is found too.

A cluster is a depth-continuous region: pixels at a person's height above the floor, cut where
depth jumps (a person stands well in front of the wall behind them); walls and furniture fail the
size test, people pass it.
"""

from __future__ import annotations

import cv2
import numpy as np

from schemas.messages import Intrinsics
from service.detect.detectors.detections import Detections
from service.detect.measurement.camera import CameraPose

MIN_PIXELS = 150
WIDTH_M = (0.25, 1.3)
HEIGHT_M = (0.9, 2.3)  # a person's visible part, at least from the waist up
FLOOR_CLEARANCE_M = 0.15
MAX_HEIGHT_M = 2.3
DEPTH_JUMP_M = 0.15  # neighbours further apart than this in depth are not one surface


def clusters(z: np.ndarray, k: Intrinsics, pose: CameraPose) -> tuple[np.ndarray, list[np.ndarray]]:
    """(boxes [N, 4] xywh, each one's pixels as flat indices) of the person-sized clusters."""
    valid = np.isfinite(z)
    zz = np.where(valid, z, 0.0).astype(np.float32)
    rows = (np.arange(z.shape[0], dtype=np.float32) - np.float32(k.cy)) / np.float32(k.fy)
    with np.errstate(invalid="ignore"):
        height = np.float32(pose.height_m) - zz * pose.height_slope(rows)[:, None]
    jump = np.zeros(z.shape, bool)
    jump[:, 1:] |= np.abs(np.diff(zz, axis=1)) > DEPTH_JUMP_M
    jump[1:, :] |= np.abs(np.diff(zz, axis=0)) > DEPTH_JUMP_M
    mask = (valid & (height > FLOOR_CLEARANCE_M) & (height < MAX_HEIGHT_M) & ~jump).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=4)
    boxes, regions = [], []
    width = z.shape[1]
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] < MIN_PIXELS:
            continue
        bx, by, bw, bh = (int(v) for v in stats[i, :4])
        sy, sx = np.nonzero(labels[by:by + bh, bx:bx + bw] == i)
        pix = (sy + by) * width + (sx + bx)
        d = float(np.median(zz.ravel()[pix]))
        wm, hm = bw * d / k.fx, bh * d / k.fy
        cut = by <= 1 or by + bh >= z.shape[0] - 1  # cut off by the frame: height unknown
        if not WIDTH_M[0] <= wm <= WIDTH_M[1] or (not cut and not HEIGHT_M[0] <= hm <= HEIGHT_M[1]):
            continue
        top = float(np.max(height.ravel()[pix]))
        if top < HEIGHT_M[0]:  # a low thing (a chair, a box): not upright
            continue
        boxes.append((bx, by, bw, bh))
        regions.append(pix)
    return np.asarray(boxes, float).reshape(-1, 4), regions


def cluster_mask(shape: tuple[int, int], regions: list[np.ndarray]) -> np.ndarray:
    mask = np.zeros(shape[0] * shape[1], bool)
    for r in regions:
        mask[r] = True
    return mask.reshape(shape)


class DepthDetector:
    def detect(self, z: np.ndarray, k: Intrinsics, pose: CameraPose) -> tuple[Detections, list[np.ndarray]]:
        boxes, regions = clusters(z, k, pose)
        if not regions:
            return Detections.empty(), []
        fill = np.array([r.size / max(b[2] * b[3], 1.0) for b, r in zip(boxes, regions)])
        return Detections(boxes, np.clip(0.4 + 0.7 * fill, 0.3, 0.95)), regions
