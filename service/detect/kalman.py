"""Constant-velocity Kalman filter on the ground plane: state [x, y, vx, vy] (m, m/s), base frame.

The filter runs per person per frame, so it is written out for its 4x4 / 2x2 shapes: no generic
linear-algebra calls (each costs more than the arithmetic here).
"""

from __future__ import annotations

import numpy as np

H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])  # we observe position only


class GroundKalman:
    """Parameters: accel_sigma (m/s², process noise: how hard people change velocity)."""

    def __init__(self, xy: np.ndarray, pos_sigma: float, accel_sigma: float = 2.5) -> None:
        self.x = np.array([xy[0], xy[1], 0.0, 0.0])
        # unknown velocity at birth: walking pace either way
        self.P = np.diag([pos_sigma**2, pos_sigma**2, 1.0, 1.0])
        self.accel_sigma = accel_sigma

    def predict(self, dt: float) -> None:
        if dt <= 0:
            return
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        a2 = self.accel_sigma**2
        q = np.zeros((4, 4))
        q[0, 0] = q[1, 1] = a2 * dt**4 / 4  # F: constant velocity; Q: white acceleration
        q[0, 2] = q[2, 0] = q[1, 3] = q[3, 1] = a2 * dt**3 / 2
        q[2, 2] = q[3, 3] = a2 * dt**2
        self.x = f @ self.x
        self.P = f @ self.P @ f.T + q

    def _innovation(self, pos_sigma: float) -> tuple[float, float, float, float]:
        """S = H P H^T + R as (a, b, c, det) for [[a, b], [b, c]]."""
        r = pos_sigma**2
        a, b, c = self.P[0, 0] + r, self.P[0, 1], self.P[1, 1] + r
        return a, b, c, a * c - b * b

    def update(self, xy: np.ndarray, pos_sigma: float) -> None:
        a, b, c, det = self._innovation(pos_sigma)
        s_inv = np.array([[c, -b], [-b, a]]) / det
        y = np.asarray(xy, float) - self.x[:2]
        gain = self.P[:, :2] @ s_inv  # P H^T S^-1
        self.x = self.x + gain @ y
        self.P = self.P - gain @ self.P[:2, :]

    def mahalanobis(self, xy: np.ndarray, pos_sigma: float) -> float:
        a, b, c, det = self._innovation(pos_sigma)
        if det <= 0:
            return float("inf")
        dx, dy = float(xy[0]) - self.x[0], float(xy[1]) - self.x[1]
        v = (c * dx * dx - 2 * b * dx * dy + a * dy * dy) / det
        return v if np.isfinite(v) else float("inf")

    @property
    def position(self) -> np.ndarray:
        return self.x[:2]

    @property
    def velocity(self) -> np.ndarray:
        return self.x[2:]
