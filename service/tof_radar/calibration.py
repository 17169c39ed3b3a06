"""Radar <-> ToF extrinsics: a corner reflector moved through the shared field of view, seen by the
radar (its strongest target) and by the ToF camera (the brightest spot of the amplitude image, at
its depth); the rigid transform tof = R radar + t that fits the pairs (Kabsch, least squares).
Plain functions on numpy arrays."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from schemas.messages import Intrinsics


def fit_rigid(radar: np.ndarray, tof: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(R, t, RMS residual m) with tof ~ R @ radar + t, from [N, 3] pairs (N >= 3, not collinear)."""
    if radar.shape != tof.shape or radar.shape[0] < 3:
        raise ValueError(f"{radar.shape[0]} pairs: at least 3 reflector positions (better 100 or more) are needed")
    ca, cb = radar.mean(axis=0), tof.mean(axis=0)
    u, _, vt = np.linalg.svd((radar - ca).T @ (tof - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    t = cb - r @ ca
    res = float(np.sqrt(np.mean(np.sum((radar @ r.T + t - tof) ** 2, axis=1))))
    return r, t, res


def reflector_in_tof(z: np.ndarray, amplitude: np.ndarray, k: Intrinsics) -> np.ndarray | None:
    """The brightest spot of the amplitude image (the reflector), at its depth, ToF optical frame."""
    amp = np.nan_to_num(amplitude, nan=0.0)
    v, u = np.unravel_index(int(np.argmax(amp)), amp.shape)
    d = z[max(v - 1, 0):v + 2, max(u - 1, 0):u + 2]
    d = d[np.isfinite(d)]
    if d.size == 0:
        return None
    depth = float(np.median(d))
    return np.array([(u - k.cx) / k.fx * depth, (v - k.cy) / k.fy * depth, depth])


def sim_pairs(r: np.ndarray, t: np.ndarray, count: int, seed: int, range_sigma_m: float = 0.02,
              angle_sigma_rad: float = 0.015, tof_sigma_m: float = 0.005) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The simulator's reflector: (radar-frame, ToF-frame) positions through the shared view, with
    a radar's range and angle noise and a ToF camera's depth noise."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        p_tof = np.array([rng.uniform(-1.2, 1.2), rng.uniform(-0.6, 0.8), 0.0])
        p_tof[2] = rng.uniform(1.0, 4.0)
        p_tof[:2] *= p_tof[2] / 3.0  # inside the cone of view
        p_radar = r.T @ (p_tof - t)
        rng_m = np.linalg.norm(p_radar) + rng.normal(0, range_sigma_m)
        direction = p_radar / np.linalg.norm(p_radar)
        tilt = Rotation.from_rotvec(rng.normal(0, angle_sigma_rad, 3)).as_matrix()
        yield (tilt @ direction) * rng_m, p_tof + rng.normal(0, tof_sigma_m, 3)


def nominal(camera_height_m: float, radar_height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of a radar (x right, y forward, z up) beside a level camera looking the same way."""
    # optical x = radar x (right), optical y = -radar z (down), optical z = radar y (forward)
    r = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    t = np.array([0.0, camera_height_m - radar_height_m, 0.0])
    return r, t
