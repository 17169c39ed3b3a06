"""How far each person's torso moved across the image since the last frame: optical flow.

A detector's box is drawn afresh on every frame, so its middle column jitters by a few pixels, and
a bearing taken from it is as much of a colour-only rig's speed error as a laser's range to
swinging legs. The torso's texture, followed from one frame to the next (pyramidal Lucas-Kanade),
moves with the body to a fraction of a pixel: its sideways flow is the person's bearing rate, so
their speed across the line of sight.
"""

from __future__ import annotations

import cv2
import numpy as np

# The torso within a person's box (fractions of its width and height): arms swing at its sides,
# legs below it, the head bobs above it.
TORSO_COLUMNS = (0.35, 0.65)
TORSO_ROWS = (0.22, 0.5)
# 3 x 4 points in a 9 px window cost a third of 4 x 6 in 15 px (1.8 against 6.1 ms a frame for
# seven people, one core) and read speed as well: thermal-rgbd speed RMS 0.107 -> 0.099 m/s on
# seeds 1, 2 (held out 9-12: 0.126 -> 0.126), camera-laser 0.160 -> 0.159 on 3, 11
GRID = (3, 4)  # points across, points down
MIN_POINTS = 6  # fewer followed than this: no reading
FORWARD_BACKWARD_PX = 0.5  # a point followed back to more than this from where it started is lost
WINDOW_PX = 9
PYRAMID_LEVELS = 2
CROP_MARGIN_PX = 40  # room about a torso's points for the window on the pyramid's top level, and the motion
LK_STOP = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.01)  # iterations, or a hundredth of a pixel


def torso_grid(boxes: np.ndarray) -> np.ndarray:
    """[B, G, 2] float32 points on a grid over each box's torso (xywh boxes, pixels)."""
    cx = np.linspace(*TORSO_COLUMNS, GRID[0])
    cy = np.linspace(*TORSO_ROWS, GRID[1])
    fx, fy = (a.ravel() for a in np.meshgrid(cx, cy))
    b = np.asarray(boxes, float).reshape(-1, 4)
    x = b[:, 0:1] + b[:, 2:3] * fx[None, :]
    y = b[:, 1:2] + b[:, 3:4] * fy[None, :]
    return np.stack([x, y], axis=2).astype(np.float32)


def torso_shift(previous: np.ndarray, current: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[B] how far (pixels, to the right) each box's torso moved from ``previous`` to ``current``
    (grey images), the median over its points that Lucas-Kanade follows back and forth to within
    FORWARD_BACKWARD_PX, NaN where too few are; and [B] how far its points' shifts spread about
    it (their median absolute deviation, pixels): an arm across the torso, a box partly off its
    person, someone passing in front."""
    grid = torso_grid(boxes)
    n_box, per = grid.shape[:2]
    h, w = current.shape[:2]
    pts = grid.reshape(-1, 2)
    inside = (pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)
    if not inside.any():
        return np.full(n_box, np.nan), np.full(n_box, np.nan)
    # only the part of the images the torsos are in: Lucas-Kanade differentiates all it is given
    x0, y0 = (np.floor(pts[inside].min(axis=0)) - CROP_MARGIN_PX).clip(0).astype(int)
    x1, y1 = np.ceil(pts[inside].max(axis=0) + CROP_MARGIN_PX).astype(int)
    shifts = np.full(pts.shape[0], np.nan)
    shifts[inside] = _shifts(previous[y0:y1, x0:x1], current[y0:y1, x0:x1], pts[inside] - [x0, y0])
    per_box = shifts.reshape(n_box, per)
    counted = np.isfinite(per_box).sum(axis=1)
    out = _row_medians(per_box, counted)
    spread = _row_medians(np.abs(per_box - out[:, None]), counted)
    enough = counted >= MIN_POINTS
    return np.where(enough, out, np.nan), np.where(enough, spread, np.nan)


def _row_medians(rows: np.ndarray, counted: np.ndarray) -> np.ndarray:
    """Each row's median over its ``counted`` finite values (NaN for none), in one sort: a
    numpy median per box, in a loop, was a third of the flow's time with seven people."""
    ordered = np.sort(rows, axis=1)  # NaN sort last
    lo = np.clip((counted - 1) // 2, 0, rows.shape[1] - 1)
    hi = np.clip(counted // 2, 0, rows.shape[1] - 1)
    picked = np.arange(rows.shape[0])
    result: np.ndarray = np.where(counted > 0, (ordered[picked, lo] + ordered[picked, hi]) / 2, np.nan)
    return result


def _shifts(previous: np.ndarray, current: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """[P] each point's shift to the right from ``previous`` to ``current``, NaN where it is lost."""
    p = np.ascontiguousarray(pts, np.float32).reshape(-1, 1, 2)
    # from this frame back to the last (the points are this frame's), then forward again to check
    back, ok_b = _follow(current, previous, p)
    again, ok_f = _follow(previous, current, back)
    fb = np.hypot(*(again - p)[:, 0, :].T)
    good = (ok_b[:, 0] == 1) & (ok_f[:, 0] == 1) & (fb < FORWARD_BACKWARD_PX)
    result: np.ndarray = np.where(good, p[:, 0, 0] - back[:, 0, 0], np.nan)
    return result


def _follow(a: np.ndarray, b: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where ``pts`` of image ``a`` are in image ``b`` (pyramidal Lucas-Kanade), and whether found."""
    found, ok, _ = cv2.calcOpticalFlowPyrLK(a, b, pts, np.empty_like(pts), winSize=(WINDOW_PX, WINDOW_PX),
                                            maxLevel=PYRAMID_LEVELS, criteria=LK_STOP)
    return np.asarray(found), np.asarray(ok)
