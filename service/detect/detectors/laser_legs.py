"""People the laser sees where the camera's detector has no box (the camera-laser rig).

Someone so near the camera that the image cuts their legs (nearer still, their head too) is
often missed by a small detector; a knee-height laser still sees their legs. A leg-sized thing
in the scan (or two, a person's two legs) that stands out from what is behind it on both sides,
where no box is, becomes a person standing there: the place is the laser's, the box the one a
person PERSON_HEIGHT_M tall and PERSON_WIDTH_M wide would have. Plain functions on numpy arrays.
"""

from __future__ import annotations

import numpy as np

from schemas.messages import Intrinsics
from service.detect.measurement.camera import CameraPose
from service.detect.measurement.measure import PERSON_HEIGHT_M, LaserInImage

THING_GAP_M = 0.15  # neighbouring points further apart than this are different things
LEGS_WIDTH_M = 0.6  # one leg, or two side by side, seen by a laser at knee height, is no wider
LEGS_APART_M = 0.45  # two things nearer than this are one person's two legs
STANDS_OUT_M = 0.3  # what is behind a pair of legs, on both sides, is at least this much further
PERSON_WIDTH_M = 0.5
BOX_MARGIN = 0.1  # a thing this near a box (a fraction of its width) is that box's person


def leg_things(base: np.ndarray) -> list[list[np.ndarray]]:
    """[K] people's legs in the scan, each a list of its legs' points ([n, 3], base frame): leg-sized
    things within LEGS_APART_M of each other that together stand out from what is behind them;
    ``base`` in scan order."""
    if base.shape[0] < 3:
        return []
    xy = base[:, :2]
    rng = np.hypot(xy[:, 0], xy[:, 1])  # from the base's origin: the laser is within centimetres of it
    cuts = np.flatnonzero(np.hypot(*np.diff(xy, axis=0).T) > THING_GAP_M) + 1
    starts, ends = np.r_[0, cuts], np.r_[cuts, base.shape[0]]
    # leg-sized things, not the background seen between someone's legs
    legs = [(s, e) for s, e in zip(starts, ends)
            if e - s >= 2 and float(np.hypot(*(xy[e - 1] - xy[s]))) <= LEGS_WIDTH_M and not _behind(rng, s, e)]
    people: list[list[tuple[int, int]]] = []
    for leg in legs:  # in scan order: a leg joins the person of the leg before it when near
        if people and float(np.hypot(*(xy[leg[0]] - xy[people[-1][-1][1] - 1]))) < LEGS_APART_M:
            people[-1].append(leg)
        else:
            people.append([leg])
    out = []
    for p in people:
        s, e = p[0][0], p[-1][1]
        if s == 0 or e == base.shape[0]:
            continue  # at the edge of the scan: it cannot be told from what is behind it
        near = min(float(rng[a:b].min()) for a, b in p)
        if min(rng[s - 1], rng[e]) - near >= STANDS_OUT_M and float(np.hypot(*(xy[e - 1] - xy[s]))) <= 2 * LEGS_APART_M:
            out.append([base[a:b] for a, b in p])
    return out


def _behind(rng: np.ndarray, s: int, e: int) -> bool:
    """Whether something beside points s:e in the scan is well in front of them."""
    near = float(rng[s:e].min())
    return any(0 <= i < rng.shape[0] and near - float(rng[i]) > STANDS_OUT_M for i in (s - 1, e))


def legs_place(legs: list[np.ndarray]) -> np.ndarray:
    """Ground xy of the person whose legs these are: the middle of their legs (each leg's median
    point), not of their points (the nearer leg shows more of them)."""
    place: np.ndarray = np.mean([np.median(leg[:, :2], axis=0) for leg in legs], axis=0)
    return place


def person_box(xy: np.ndarray, k: Intrinsics, pose: CameraPose, size: tuple[int, int]) -> np.ndarray | None:
    """The image box (xywh, clipped to ``size`` = (w, h)) of a person standing at ground ``xy``
    (base frame), or None when they are not in front of the camera."""
    out = np.asarray(xy, float) - pose.origin[:2]
    dist = float(np.hypot(*out))
    if dist < 0.3:
        return None
    side = np.array([-out[1], out[0]]) / dist * PERSON_WIDTH_M / 2
    corners = np.array([[*(xy + s * side), z] for s in (-1, 1) for z in (0.0, PERSON_HEIGHT_M)])
    opt = pose.to_optical(corners)
    if (opt[:, 2] < 0.3).any():
        return None
    u = k.fx * opt[:, 0] / opt[:, 2] + k.cx
    v = k.fy * opt[:, 1] / opt[:, 2] + k.cy
    x0, x1 = float(np.clip(u.min(), 0, size[0])), float(np.clip(u.max(), 0, size[0]))
    y0, y1 = float(np.clip(v.min(), 0, size[1])), float(np.clip(v.max(), 0, size[1]))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    return np.array([x0, y0, x1 - x0, y1 - y0])


def unboxed_legs(scan: LaserInImage, boxes: np.ndarray, k: Intrinsics, pose: CameraPose, size: tuple[int, int],
                 max_range_m: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(ground xy, box) of each person's legs in the image within ``max_range_m`` that no box
    ([N, 4] xywh) covers: someone the detector missed. Nearest first, and legs behind someone
    found so (in their box) are theirs or hidden by them."""
    places = [legs_place(legs) for legs in leg_things(scan.base)]
    places = sorted((p for p in places if float(np.hypot(*(p - pose.origin[:2]))) <= max_range_m),
                    key=lambda p: float(np.hypot(*(p - pose.origin[:2]))))
    covering = [b for b in np.asarray(boxes, float).reshape(-1, 4)]
    out = []
    for xy in places:
        opt = pose.to_optical(np.array([*xy, pose.origin[2]]))
        if opt[2] < 0.3:
            continue
        mid = float(k.fx * opt[0] / opt[2] + k.cx)
        if not 0 <= mid < size[0]:
            continue
        if any(b[0] - BOX_MARGIN * b[2] <= mid <= b[0] + (1 + BOX_MARGIN) * b[2] for b in covering):
            continue
        box = person_box(xy, k, pose, size)
        if box is not None:
            out.append((xy, box))
            covering.append(box)
    return out
