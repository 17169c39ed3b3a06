"""Cutting a warm region that holds several tracked people into one region per person.

Two people who touch in the thermal image (one half behind the other, or side by side at one
depth) make one warm region, and the detector alone cannot tell them apart. The tracker can: it
knows where each of them should be now. Each pixel of the region goes to the nearest predicted
person on the ground; pixels near nobody (warm rims on the background) go to no one.
"""

from __future__ import annotations

import numpy as np

from schemas.messages import Intrinsics
from service.detect.camera import CameraPose

BODY_RADIUS_M = 0.45  # a pixel this close (on the ground) to a predicted person may be theirs
MIN_SHARE = 0.15  # each person cut out holds at least this share of the region's pixels


def ground_xy(pix: np.ndarray, depth_m: np.ndarray, k: Intrinsics, pose: CameraPose) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame ground position [N, 2] of the pixels (flat indices) that have depth, and those pixels."""
    d = depth_m.ravel()[pix]
    ok = np.isfinite(d)
    pix, d = pix[ok], d[ok]
    v, u = np.divmod(pix, depth_m.shape[1])
    opt = np.stack([(u - k.cx) / k.fx * d, (v - k.cy) / k.fy * d, d], axis=1)
    return pose.to_base(opt)[:, :2], pix


def split_by_tracks(region: np.ndarray, depth_m: np.ndarray, k: Intrinsics, pose: CameraPose,
                    people_xy: np.ndarray, min_pixels: int) -> list[np.ndarray]:
    """The region cut into one part per predicted person it holds, or [region] when it holds
    fewer than two. ``people_xy`` [T, 2]: where the tracked people should be now (base frame)."""
    if people_xy.shape[0] < 2 or region.size < 2 * min_pixels:
        return [region]
    sample = region[:: max(1, region.size // 4000)]
    xy, pix = ground_xy(sample, depth_m, k, pose)
    if pix.size < 2 * min_pixels:
        return [region]
    # only people whose predicted place the region reaches at all
    dist = np.hypot(xy[:, None, 0] - people_xy[None, :, 0], xy[:, None, 1] - people_xy[None, :, 1])
    owner = np.argmin(dist, axis=1)
    near = dist[np.arange(owner.size), owner] < BODY_RADIUS_M
    counts = np.bincount(owner[near], minlength=people_xy.shape[0])
    held = np.flatnonzero(counts >= MIN_SHARE * pix.size)
    if held.size < 2:
        return [region]
    # the cut is decided on the sample; every pixel of the region follows its nearest person
    xy_all, pix_all = ground_xy(region, depth_m, k, pose)
    sub = people_xy[held]
    dist = np.hypot(xy_all[:, None, 0] - sub[None, :, 0], xy_all[:, None, 1] - sub[None, :, 1])
    owner = np.argmin(dist, axis=1)
    near = dist[np.arange(owner.size), owner] < BODY_RADIUS_M
    return [pix_all[near & (owner == j)] for j in range(held.size)]
