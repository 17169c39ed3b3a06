"""Constant-velocity Kalman filter on the ground plane: state [x, y, vx, vy] (m, m/s), base frame.

The filter runs per person per frame, so it is written out for its 4x4 / 2x2 shapes: no generic
linear-algebra calls (each costs more than the arithmetic here).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


def huber_scale(m2: float, limit: float) -> float:
    """How much a reading's noise (its sigma) grows with its squared innovation ``m2`` (Huber): 1 up
    to ``limit``, then so that it counts as a reading at the limit would."""
    return float(np.sqrt(m2 / limit)) if m2 > limit else 1.0


ACCEL_TAU_S = 1.0  # people keep speeding up or slowing down for about a second, not for ever
MAX_SPEED_MPS = 3.0  # faster than a person runs indoors: a filter that says so has lost its person
UNKNOWN_VELOCITY_VAR = 1.0  # (m/s)²: a velocity not yet measured is walking pace either way


@lru_cache(maxsize=64)
def _transition(n: int, dt: float, accel_sigma: float, jerk_sigma: float | None) -> tuple[np.ndarray, np.ndarray]:
    """F and Q for one time step (cached: frames come at a steady rate, so dt repeats)."""
    f = np.eye(n)
    f[0, 2] = f[1, 3] = dt
    q = np.zeros((n, n))
    if n == 4:
        scale = accel_sigma**2  # F: constant velocity; Q: white acceleration
        blocks = {(0, 0): dt**4 / 4, (0, 1): dt**3 / 2, (1, 1): dt**2}
    else:
        f[0, 4] = f[1, 5] = dt * dt / 2  # F: constant acceleration; Q: white jerk
        f[2, 4] = f[3, 5] = dt
        # acceleration fades (Singer): a person hidden for seconds is not still accelerating
        f[4, 4] = f[5, 5] = float(np.exp(-dt / ACCEL_TAU_S))
        scale = jerk_sigma**2  # type: ignore[operator]
        blocks = {(0, 0): dt**6 / 36, (0, 1): dt**5 / 12, (0, 2): dt**4 / 6,
                  (1, 1): dt**4 / 4, (1, 2): dt**3 / 2, (2, 2): dt**2}
    for (i, j), v in blocks.items():
        for axis in (0, 1):
            q[2 * i + axis, 2 * j + axis] = q[2 * j + axis, 2 * i + axis] = scale * v
    f.setflags(write=False)
    q.setflags(write=False)
    return f, q


class GroundKalman:
    """Ground-plane tracking filter.

    Parameters
    ----------
    accel_sigma: constant-velocity model: white acceleration (m/s²), how hard people change velocity.
    jerk_sigma: when given, a constant-acceleration model with white jerk (m/s³) instead: people
        speed up and slow down over about a second, which a constant-velocity filter follows late.

    The state is [x, y, vx, vy] (plus [ax, ay] for the acceleration model).
    """

    def __init__(self, xy: np.ndarray, pos_sigma: float, accel_sigma: float = 2.5, jerk_sigma: float | None = None) -> None:
        n = 6 if jerk_sigma else 4
        self.x = np.zeros(n)
        self.x[:2] = xy
        self.P = np.diag([pos_sigma**2, pos_sigma**2] + [UNKNOWN_VELOCITY_VAR] * (n - 2))
        self.accel_sigma, self.jerk_sigma = accel_sigma, jerk_sigma
        self.rejected = 0  # readings not taken because they made the state not finite

    def forget_velocity(self) -> None:
        """The velocity (and acceleration) unknown again, as at birth: someone who may walk off at
        any pace."""
        self.P[2:, 2:] = np.eye(self.x.shape[0] - 2) * UNKNOWN_VELOCITY_VAR

    def predict(self, dt: float) -> None:
        GroundKalman.predict_all([self], dt)

    @staticmethod
    def predict_all(filters: list[GroundKalman], dt: float) -> None:
        """predict(dt) for many filters of one model at once (one batched product, not one each)."""
        if dt <= 0 or not filters:
            return
        first = filters[0]
        f, q = _transition(first.x.shape[0], round(dt, 4), first.accel_sigma, first.jerk_sigma)
        x = np.array([k.x for k in filters]) @ f.T
        p = f @ np.array([k.P for k in filters]) @ f.T + q
        speed = np.hypot(x[:, 2], x[:, 3])
        fast = speed > MAX_SPEED_MPS
        if fast.any():  # coasting on a bad velocity: keep its direction, not its size
            x[fast, 2:4] *= (MAX_SPEED_MPS / speed[fast])[:, None]
        for k, xi, pi in zip(filters, x, p):
            k.x, k.P = xi, pi

    def _innovation(self, pos_sigma: float, axis: np.ndarray | None = None,
                    across_sigma: float | None = None) -> tuple[float, float, float, float]:
        """S = H P H^T + R as (a, b, c, det) for [[a, b], [b, c]]; R is pos_sigma² every way, or
        along ``axis`` with ``across_sigma`` across it."""
        if axis is None or across_sigma is None:
            r = pos_sigma**2
            a, b, c = self.P[0, 0] + r, self.P[0, 1], self.P[1, 1] + r
        else:
            along = np.outer(axis, axis)
            rm = pos_sigma**2 * along + across_sigma**2 * (np.eye(2) - along)
            a, b, c = self.P[0, 0] + rm[0, 0], self.P[0, 1] + rm[0, 1], self.P[1, 1] + rm[1, 1]
        return a, b, c, a * c - b * b

    def update(self, xy: np.ndarray, pos_sigma: float, axis: np.ndarray | None = None,
               across_sigma: float | None = None) -> None:
        """A position reading; with ``axis`` (a unit vector) and ``across_sigma``, its noise is
        ``pos_sigma`` along the axis and ``across_sigma`` across it (a range and a bearing)."""
        a, b, c, det = self._innovation(pos_sigma, axis, across_sigma)
        s_inv = np.array([[c, -b], [-b, a]]) / det
        y = np.asarray(xy, float) - self.x[:2]
        gain = self.P[:, :2] @ s_inv  # P H^T S^-1
        self._take(self.x + gain @ y, self.P - gain @ self.P[:2, :])

    def update_radial(self, u: np.ndarray, radial_mps: float, sigma: float, robust_chi2: float | None = None) -> None:
        """A reading of the velocity along unit vector ``u``: a Doppler one (``u`` from the radar to the
        person), a bearing's rate (across the line of sight), or none at all (standing). With
        ``robust_chi2``, a reading whose squared innovation is beyond it has its noise's variance
        grown by the ratio of the two, as the places' Huber test does (huber_scale): it pulls the
        filter less than a reading at that limit would."""
        n = self.x.shape[0]
        h = np.zeros(n)
        h[2:4] = u
        ph = self.P @ h
        hph = float(h @ ph)
        y = radial_mps - float(h @ self.x)
        if robust_chi2 is not None:
            sigma *= huber_scale(y * y / (hph + sigma * sigma), robust_chi2)
        s = hph + sigma * sigma
        gain = ph / s
        self._take(self.x + gain * y, self.P - np.outer(gain, ph))

    def _take(self, x: np.ndarray, p: np.ndarray) -> None:
        """The updated state, unless a reading made it not finite (a NaN flow or Doppler): then
        the reading is not taken. (One such reading left a track's velocity NaN for good, and
        every frame the track was in failed to publish: found by a one-hour soak.)"""
        if np.isfinite(x).all() and np.isfinite(p).all():
            self.x, self.P = x, p
        else:
            self.rejected += 1

    def mahalanobis(self, xy: np.ndarray, pos_sigma: float, axis: np.ndarray | None = None,
                    across_sigma: float | None = None) -> float:
        """The squared innovation of a position reading, its noise as in ``update``."""
        a, b, c, det = self._innovation(pos_sigma, axis, across_sigma)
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
        return self.x[2:4]
