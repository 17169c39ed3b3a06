"""Constant-velocity Kalman filter on the ground plane: state [x, y, vx, vy] (m, m/s), base frame."""

from __future__ import annotations

import numpy as np

H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])  # we observe position only


class GroundKalman:
    """Parameters: accel_sigma (m/s², process noise: how hard people change velocity)."""

    def __init__(self, xy: np.ndarray, pos_sigma: float, accel_sigma: float = 1.5) -> None:
        self.x = np.array([xy[0], xy[1], 0.0, 0.0])
        # unknown velocity at birth: walking pace either way
        self.P = np.diag([pos_sigma**2, pos_sigma**2, 1.0, 1.0])
        self.accel_sigma = accel_sigma

    def predict(self, dt: float) -> None:
        if dt <= 0:
            return
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        q1 = np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]]) * self.accel_sigma**2
        q = np.zeros((4, 4))
        q[np.ix_([0, 2], [0, 2])] = q1
        q[np.ix_([1, 3], [1, 3])] = q1
        self.x = f @ self.x
        self.P = f @ self.P @ f.T + q

    def update(self, xy: np.ndarray, pos_sigma: float) -> None:
        r = np.eye(2) * pos_sigma**2
        y = np.asarray(xy, float) - H @ self.x
        s = H @ self.P @ H.T + r
        gain = self.P @ H.T @ np.linalg.inv(s)
        self.x = self.x + gain @ y
        self.P = (np.eye(4) - gain @ H) @ self.P

    def mahalanobis(self, xy: np.ndarray, pos_sigma: float) -> float:
        s = H @ self.P @ H.T + np.eye(2) * pos_sigma**2
        y = np.asarray(xy, float) - H @ self.x
        v = float(y @ np.linalg.solve(s, y))
        return v if np.isfinite(v) else float("inf")

    @property
    def position(self) -> np.ndarray:
        return self.x[:2]

    @property
    def velocity(self) -> np.ndarray:
        return self.x[2:]
