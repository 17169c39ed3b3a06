"""Legs in a 2-D laser scan (a knee-height scanner sees people as pairs of small arcs): the scan
cut into segments at range jumps, the segments a leg wide kept, and legs within a stride of each
other paired into people. Plain functions on one scan's ranges.

Geometry alone: on the leg_tracker recordings it finds 89 % of the annotated legs, but in a
furnished room every chair and table leg is a leg too (`fusewatch eval-laser`). So it is the
laser-only baseline the evaluation reports, not a person detector the service runs: the
camera-laser rig finds people in the image and ranges them with the laser."""

from __future__ import annotations

import numpy as np

JUMP_M = 0.12  # neighbouring returns further apart than this belong to different things
LEG_WIDTH_M = (0.05, 0.25)  # a leg's chord, one side of it seen
MIN_POINTS = 3
MAX_RANGE_M = 8.0  # beyond this a leg is a point or two
PAIR_M = 0.55  # two legs of one person stand this close at most (a stride, sideways)


def scan_points(ranges: np.ndarray, angle_min: float, increment: float, range_min: float = 0.03,
                range_max: float = MAX_RANGE_M) -> tuple[np.ndarray, np.ndarray]:
    """(beam indices, xy [N, 2]) of the valid returns, laser frame (x forward, y left)."""
    r = np.asarray(ranges, float)
    idx = np.flatnonzero(np.isfinite(r) & (r > range_min) & (r < range_max))
    ang = angle_min + idx * increment
    return idx, np.stack([r[idx] * np.cos(ang), r[idx] * np.sin(ang)], axis=1)


def segments(idx: np.ndarray, xy: np.ndarray, jump_m: float = JUMP_M) -> list[np.ndarray]:
    """Runs of consecutive valid beams whose neighbours are within ``jump_m`` (index arrays into xy)."""
    if len(xy) == 0:
        return []
    gap = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    cut = np.flatnonzero((gap > jump_m) | (np.diff(idx) > 2)) + 1  # a missing beam or two is not a cut
    return [s for s in np.split(np.arange(len(xy)), cut) if len(s)]


def legs(ranges: np.ndarray, angle_min: float, increment: float) -> np.ndarray:
    """Leg centres [M, 2] (m, laser frame) in one scan: segments of at least MIN_POINTS returns
    whose chord is a leg's width, and which bulge towards the scanner (an arc, not a flat wall)."""
    idx, xy = scan_points(ranges, angle_min, increment)
    found = []
    for s in segments(idx, xy):
        if len(s) < MIN_POINTS:
            continue
        p = xy[s]
        width = float(np.linalg.norm(p[-1] - p[0]))
        if not LEG_WIDTH_M[0] <= width <= LEG_WIDTH_M[1]:
            continue
        # a leg is convex towards the scanner: its middle is nearer than the chord's middle
        mid = p[len(p) // 2]
        if np.linalg.norm(mid) > np.linalg.norm((p[0] + p[-1]) / 2) + 0.01:
            continue
        found.append(p.mean(axis=0))
    return np.asarray(found, float).reshape(-1, 2)


def people_from_legs(leg_xy: np.ndarray) -> np.ndarray:
    """People [K, 2]: legs paired greedily with their nearest neighbour within PAIR_M (the pair's
    middle); a leg left alone is a person too (the other one hidden behind it)."""
    left = list(range(len(leg_xy)))
    out = []
    while left:
        i = left.pop(0)
        if left:
            d = np.linalg.norm(leg_xy[left] - leg_xy[i], axis=1)
            j = int(np.argmin(d))
            if d[j] <= PAIR_M:
                out.append((leg_xy[i] + leg_xy[left.pop(j)]) / 2)
                continue
        out.append(leg_xy[i])
    return np.asarray(out, float).reshape(-1, 2)
