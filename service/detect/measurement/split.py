"""Cutting a warm region that holds several tracked people into one region per person.

Two people who touch in the thermal image (one half behind the other, or side by side at one
depth) make one warm region, and the detector alone cannot tell them apart. The tracker can: it
knows where each of them should be now. Each pixel of the region goes to the nearest predicted
person on the ground; pixels near nobody (warm rims on the background) go to no one.
"""

from __future__ import annotations

import numpy as np

from schemas.messages import Intrinsics
from service.detect.measurement.boxes import spread
from service.detect.measurement.camera import CameraPose

BODY_RADIUS_M = 0.45  # a pixel this close (on the ground) to a predicted person may be theirs
MIN_SHARE = 0.15  # each person cut out holds at least this share of the region's pixels


def ground_xy(pix: np.ndarray, depth_m: np.ndarray, k: Intrinsics, pose: CameraPose) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame ground position [N, 2] of the pixels (flat indices) that have depth, and those pixels."""
    d = depth_m.ravel()[pix]
    ok = np.isfinite(d)
    pix, d = pix[ok], d[ok]
    v, u = np.divmod(pix, depth_m.shape[1])
    # base = R @ (a d, b d, d) + t, and only x, y of it are needed
    r, t = pose.rotation(), pose.origin
    a, b = (u - k.cx) / k.fx, (v - k.cy) / k.fy
    gx = d * (r[0, 0] * a + r[0, 1] * b + r[0, 2]) + t[0]
    gy = d * (r[1, 0] * a + r[1, 1] * b + r[1, 2]) + t[1]
    return np.stack([gx, gy], axis=1), pix


def _nearest(xy: np.ndarray, people_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point: the index of the nearest person, and whether they are within BODY_RADIUS_M."""
    dist2 = (xy[:, None, 0] - people_xy[None, :, 0]) ** 2 + (xy[:, None, 1] - people_xy[None, :, 1]) ** 2
    owner = np.argmin(dist2, axis=1)
    return owner, dist2[np.arange(owner.size), owner] < BODY_RADIUS_M**2


def split_by_tracks(region: np.ndarray, depth_m: np.ndarray, k: Intrinsics, pose: CameraPose,
                    people_xy: np.ndarray, min_pixels: int) -> list[np.ndarray]:
    """The region cut into one part per predicted person it holds, or [region] when it holds
    fewer than two. ``people_xy`` [T, 2]: where the tracked people should be now (base frame)."""
    if people_xy.shape[0] < 2 or region.size < 2 * min_pixels:
        return [region]
    # decided on a sparse sample, against only the people the region comes near at all
    xy, pix = ground_xy(spread(region, 600), depth_m, k, pose)
    if pix.size < 20:
        return [region]
    lo, hi = xy.min(axis=0) - BODY_RADIUS_M, xy.max(axis=0) + BODY_RADIUS_M
    cand = np.flatnonzero(((people_xy >= lo) & (people_xy <= hi)).all(axis=1))
    if cand.size < 2:
        return [region]
    owner, near = _nearest(xy, people_xy[cand])
    counts = np.bincount(owner[near], minlength=cand.size)
    held = cand[counts >= MIN_SHARE * pix.size]
    if held.size < 2:
        return [region]
    # every pixel of the region follows its nearest person; pixels near nobody go to no one
    xy_all, pix_all = ground_xy(region, depth_m, k, pose)
    owner, near = _nearest(xy_all, people_xy[held])
    return [pix_all[near & (owner == j)] for j in range(held.size)]
