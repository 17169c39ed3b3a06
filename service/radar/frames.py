"""The radar's frame and the robot's: the one place the axes are turned.

The radar chain gives positions in the radar's frame (x right, y forward, z up); people are in the
base frame (x forward, y left, z up). The radar worker publishes both (``xyz_m``, and
``base_xyz_m`` through the radar's configured mount); a reader of targets takes the base frame's
through ``target_base_xyz``, which turns the radar frame's when a publisher gave no base frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from schemas import RadarTarget
from service.config.workers import LevelMount


def radar_to_base(xyz: np.ndarray, mount: LevelMount | None = None) -> np.ndarray:
    """Radar frame (x right, y forward, z up) [n, 3] to base frame (x forward, y left, z up), the
    radar at ``mount`` (None: at the base's origin, facing forward)."""
    fwd, left, up = xyz[:, 1], -xyz[:, 0], xyz[:, 2]
    if mount is None:
        return np.stack([fwd, left, up], axis=1)
    c, s = math.cos(mount.yaw_rad), math.sin(mount.yaw_rad)
    return np.stack([mount.x_m + c * fwd - s * left, mount.y_m + s * fwd + c * left, mount.z_m + up], axis=1)


def target_base_xyz(targets: Sequence[RadarTarget]) -> np.ndarray:
    """Each target's base-frame position [n, 3]: as published, else its radar-frame position turned."""
    out = np.zeros((len(targets), 3))
    for i, t in enumerate(targets):
        out[i] = t.base_xyz_m if t.base_xyz_m is not None else radar_to_base(np.array([t.xyz_m], float))[0]
    return out
