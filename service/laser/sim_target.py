"""The simulator's laser calibration target: a checkerboard on a stand tall enough to cross the
laser's plane, in random poses in front of the rig; what the camera and the laser see of it."""

from __future__ import annotations

from collections.abc import Iterator

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from schemas.messages import Intrinsics
from service.laser.calibration import PATTERN, SQUARE_M, Extrinsics

BOARD_MARGIN_M = 0.06
STAND_BOTTOM_M = 0.05  # the board's panel reaches almost to the floor: the laser plane crosses it


def _board_pose(rng: np.random.Generator, camera_height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Board-frame -> camera optical frame (R, t): 1.2-2.5 m ahead, yawed and tilted a little."""
    yaw, tilt = rng.uniform(-0.6, 0.6), rng.uniform(-0.45, 0.45)
    r = Rotation.from_euler("yx", [yaw, tilt]).as_matrix()
    cols, rows = PATTERN
    centre = np.array([(cols - 1) * SQUARE_M / 2, (rows - 1) * SQUARE_M / 2, 0.0])
    dist = rng.uniform(1.2, 2.5)
    t = np.array([rng.uniform(-0.3, 0.3) * dist, rng.uniform(-0.1, 0.2), dist]) - r @ centre
    return r, t


def render(k: Intrinsics, size: tuple[int, int], r: np.ndarray, t: np.ndarray, noise: float,
           rng: np.random.Generator) -> np.ndarray:
    """The board (white margin, black and white squares) over a grey room, as the camera sees it."""
    w, h = size
    img = np.full((h, w), 110, np.uint8)
    cols, rows = PATTERN
    kk = np.array([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1.0]])

    def project(pts: np.ndarray) -> np.ndarray:
        c = pts @ r.T + t
        uv: np.ndarray = (c[:, :2] / c[:, 2:3]) * [kk[0, 0], kk[1, 1]] + [kk[0, 2], kk[1, 2]]
        return uv

    m = BOARD_MARGIN_M + SQUARE_M
    outer = np.array([[-m, -m, 0], [cols * SQUARE_M + m - SQUARE_M, -m, 0],
                      [cols * SQUARE_M + m - SQUARE_M, rows * SQUARE_M + m - SQUARE_M, 0],
                      [-m, rows * SQUARE_M + m - SQUARE_M, 0]])
    cv2.fillConvexPoly(img, np.round(project(outer) * 16).astype(np.int32), 235, cv2.LINE_AA, 4)
    for j in range(-1, rows):
        for i in range(-1, cols):
            if (i + j) % 2:
                continue
            sq = np.array([[i, j, 0], [i + 1, j, 0], [i + 1, j + 1, 0], [i, j + 1, 0]], float) * SQUARE_M
            cv2.fillConvexPoly(img, np.round(project(sq) * 16).astype(np.int32), 25, cv2.LINE_AA, 4)
    noisy = img.astype(np.float32) + rng.normal(0, noise, img.shape)
    out: np.ndarray = cv2.cvtColor(np.clip(noisy, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    return out


def scan(truth: Extrinsics, r: np.ndarray, t: np.ndarray, angles: np.ndarray, camera_height_m: float,
         noise_m: float, rng: np.random.Generator, wall_m: float = 6.0) -> np.ndarray:
    """Laser ranges: the board panel (the pattern's plane, down to near the floor) where its rays
    meet it, the room's wall elsewhere."""
    cols, rows = PATTERN
    d = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)  # laser frame rays
    origin_c = truth.laser_to_camera(np.zeros((1, 3)))[0]
    dirs_c = d @ truth.phi  # rotate directions only: Phi^T d, row-wise
    n, off = r[:, 2], float(r[:, 2] @ t)
    denom = dirs_c @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (off - origin_c @ n) / denom
    hit = origin_c + lam[:, None] * dirs_c
    local = (hit - t) @ r  # board frame
    m = BOARD_MARGIN_M
    # the panel spans the pattern's width plus margins, and from above the pattern down to the floor
    bottom_y = (camera_height_m - STAND_BOTTOM_M)  # optical y of the floor is +height below the camera
    inside = (lam > 0) & (local[:, 0] > -m - SQUARE_M) & (local[:, 0] < cols * SQUARE_M + m) & (local[:, 1] > -m - SQUARE_M) \
        & (hit[:, 1] < bottom_y)
    ranges = np.where(inside, lam, wall_m / np.maximum(np.cos(angles), 0.2))
    out: np.ndarray = (ranges + rng.normal(0, noise_m, ranges.shape)).astype(np.float32)
    return out


def views(truth: Extrinsics, k: Intrinsics, size: tuple[int, int], count: int, seed: int, camera_height_m: float,
          angles: np.ndarray, pixel_noise: float = 2.0, range_noise_m: float = 0.01
          ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(image, scan) of COUNT poses of the board."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        r, t = _board_pose(rng, camera_height_m)
        yield render(k, size, r, t, pixel_noise, rng), scan(truth, r, t, angles, camera_height_m, range_noise_m, rng)
