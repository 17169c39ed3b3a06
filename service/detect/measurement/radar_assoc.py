"""Gating radar targets to people by ground range and azimuth from the robot's origin."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment


def associate(people_xy: list[np.ndarray | None], targets_xy: np.ndarray, max_range_diff_m: float = 0.5,
              max_azimuth_diff_rad: float = math.radians(12)) -> dict[int, int]:
    """person index -> target index, one to one, within both gates."""
    if targets_xy.shape[0] == 0:
        return {}
    idx = [i for i, p in enumerate(people_xy) if p is not None]
    if not idx:
        return {}
    p = np.asarray([people_xy[i] for i in idx], float)
    pr, pa = np.hypot(p[:, 0], p[:, 1]), np.arctan2(p[:, 1], p[:, 0])
    tr, ta = np.hypot(targets_xy[:, 0], targets_xy[:, 1]), np.arctan2(targets_xy[:, 1], targets_xy[:, 0])
    dr = np.abs(pr[:, None] - tr[None, :])
    da = np.abs(np.angle(np.exp(1j * (pa[:, None] - ta[None, :]))))
    ok = (dr <= max_range_diff_m) & (da <= max_azimuth_diff_rad)
    cost = np.where(ok, dr / max_range_diff_m + da / max_azimuth_diff_rad, 1e6)
    rows, cols = linear_sum_assignment(cost)
    return {idx[r]: int(c) for r, c in zip(rows, cols) if ok[r, c]}
