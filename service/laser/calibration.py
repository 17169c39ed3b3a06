"""Laser <-> camera extrinsic calibration (camera-laser-fusion-amr-fleet.txt, after Zhang and Pless):
a checkerboard seen by the camera (its plane, from the corners and the camera's intrinsics) and by
the laser (the scan points on it), in several poses; the rigid transform of eq. (3),
L_p = Phi C_p + Delta, is the one that puts every laser point on its board's plane.

Frames: the camera's optical frame (x right, y down, z forward) and the laser's (x forward, y
left, z up). Plain functions on numpy arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from schemas.messages import Intrinsics
from service.detect.measurement.camera import CameraPose

PATTERN = (7, 5)  # inner corners of the board
SQUARE_M = 0.08
SEGMENT_JUMP_M = 0.15  # consecutive scan points further apart than this are different objects
MIN_BOARD_POINTS = 5


@dataclass(frozen=True)
class Plane:
    normal: np.ndarray  # unit, camera optical frame
    offset_m: float  # normal . p = offset for points p on the plane


@dataclass(frozen=True)
class Extrinsics:
    phi: np.ndarray  # 3x3: camera optical -> laser
    delta: np.ndarray  # 3: the camera's origin in the laser frame
    residual_m: float  # RMS distance of the laser points from their boards' planes

    def laser_to_camera(self, p_laser: np.ndarray) -> np.ndarray:
        result: np.ndarray = (np.asarray(p_laser, float) - self.delta) @ self.phi  # Phi^T (p - Delta), row-wise
        return result


def matrix(k: Intrinsics) -> np.ndarray:
    return np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]])


def board_corners_m(pattern: tuple[int, int] = PATTERN, square_m: float = SQUARE_M) -> np.ndarray:
    """The inner corners in the board's own frame (z = 0), row by row as OpenCV finds them."""
    cols, rows = pattern
    xs, ys = np.meshgrid(np.arange(cols) * square_m, np.arange(rows) * square_m)
    return np.stack([xs.ravel(), ys.ravel(), np.zeros(cols * rows)], axis=1).astype(np.float32)


def board_plane(image: np.ndarray, k: Intrinsics, pattern: tuple[int, int] = PATTERN,
                square_m: float = SQUARE_M) -> Plane | None:
    """The board's plane in the camera frame, or None when the corners are not all found."""
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    found, corners = cv2.findChessboardCorners(gray, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        return None
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3))
    ok, rvec, tvec = cv2.solvePnP(board_corners_m(pattern, square_m), corners, matrix(k), None)
    if not ok:
        return None
    r = cv2.Rodrigues(rvec)[0]
    n = r[:, 2]
    t = tvec.ravel()
    if n @ t < 0:
        n = -n
    return Plane(n / np.linalg.norm(n), float(n @ t / np.linalg.norm(n)))


def board_points(ranges_m: np.ndarray, angle_min: float, angle_step: float) -> np.ndarray | None:
    """The scan points on the board (laser frame, [N, 3]): the nearest object of the scan, a run of
    points with no jump between them (the board stands in front of everything else)."""
    ang = angle_min + angle_step * np.arange(ranges_m.shape[0])
    ok = np.isfinite(ranges_m)
    if ok.sum() < MIN_BOARD_POINTS:
        return None
    r, a = ranges_m[ok].astype(float), ang[ok]
    xy = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    breaks = np.flatnonzero(np.linalg.norm(np.diff(xy, axis=0), axis=1) > SEGMENT_JUMP_M) + 1
    segments = [s for s in np.split(np.arange(len(r)), breaks) if len(s) >= MIN_BOARD_POINTS]
    if not segments:
        return None
    best = min(segments, key=lambda s: float(np.median(r[s])))
    return np.column_stack([xy[best], np.zeros(len(best))])


def solve(planes: list[Plane], points: list[np.ndarray], phi0: np.ndarray, delta0: np.ndarray) -> Extrinsics:
    """The transform that puts each view's laser points on that view's plane (least squares from a
    first guess: the mounts in the configuration are close enough)."""
    if len(planes) < 3:
        raise ValueError(f"{len(planes)} usable views: at least 3 board poses (better 10-20, tilted differently) are needed")

    def residuals(x: np.ndarray) -> np.ndarray:
        phi = Rotation.from_rotvec(x[:3]).as_matrix()
        out = [(p - x[3:]) @ phi @ pl.normal - pl.offset_m for pl, p in zip(planes, points)]
        return np.concatenate(out)

    x0 = np.concatenate([Rotation.from_matrix(phi0).as_rotvec(), delta0])
    fit = least_squares(residuals, x0, loss="soft_l1", f_scale=0.02)
    phi = Rotation.from_rotvec(fit.x[:3]).as_matrix()
    return Extrinsics(phi, fit.x[3:].copy(), float(np.sqrt(np.mean(residuals(fit.x) ** 2))))


def rotation_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(math.degrees(Rotation.from_matrix(a @ b.T).magnitude()))


def nominal(camera: CameraPose, laser: CameraPose) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Delta) of the mounts in the configuration (the laser level, at its height and yaw):
    the first guess, and what the calibrated transform is compared with."""
    to_laser = laser.rotation_level()  # laser frame axes in base
    phi = to_laser.T @ camera.rotation()
    delta = to_laser.T @ (camera.origin - laser.origin)
    return phi, delta


def laser_mount(ext: Extrinsics, camera: CameraPose) -> dict[str, float]:
    """The laser's pose on the robot (x, y, z, yaw; level) from the calibrated transform and the
    camera's pose: what ``[workers.detect.laser_mount]`` takes."""
    origin = camera.to_base(ext.laser_to_camera(np.zeros((1, 3))))[0]
    x_axis = camera.rotation() @ ext.phi[0]  # the laser's x axis, base frame
    return {"x_m": round(float(origin[0]), 4), "y_m": round(float(origin[1]), 4), "z_m": round(float(origin[2]), 4),
            "yaw_rad": round(float(math.atan2(x_axis[1], x_axis[0])), 5)}
