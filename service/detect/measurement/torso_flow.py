"""How fast each placed person crosses the line of sight, from their torso's flow across the
image between two frames (image_motion.py): the bearing's rate times the laser's or depth's range.
It keeps the previous frame's gray image."""

from __future__ import annotations

import cv2
import numpy as np

from schemas import FusedFrame
from service.config import DetectWorker
from service.detect.measurement.camera import CameraPose
from service.detect.measurement.image_motion import torso_shift
from service.detect.measurement.measure import Measurement, VelocityReading, box_bearing

FLOW_MAX_GAP_S = 0.2  # frames further apart than this: a torso may have moved too far to follow
# a torso's shift is trusted to flow_sigma_px plus this many times how far its points disagree (an
# arm across it, a box half off its person): camera-laser speed RMS 0.169 -> 0.160 m/s
FLOW_SPREAD_WEIGHT = 3.0
FLOW_SIGMA_FLOOR_MPS = 0.05  # a torso sways a few centimetres as its person walks


class TorsoFlow:
    def __init__(self, cfg: DetectWorker, pose: CameraPose) -> None:
        self.cfg, self.pose = cfg, pose
        self.previous: tuple[int, np.ndarray] | None = None  # (stamp, gray image)

    def __call__(self, f: FusedFrame, stamp_ns: int, ms: list[Measurement]) -> None:
        """Each measurement's velocity across the line of sight, when ``flow_sigma_px`` is set
        and the last frame is recent (none for the first frame, or after a gap)."""
        shifts = self._shifts(f, stamp_ns, ms)
        if shifts is not None:
            self._across(ms, *shifts, f)

    def _shifts(self, f: FusedFrame, stamp_ns: int, ms: list[Measurement]) -> tuple[np.ndarray, np.ndarray, float] | None:
        if self.cfg.flow_sigma_px is None or f.bearing_rad is not None:
            return None
        gray = cv2.cvtColor(f.color, cv2.COLOR_BGR2GRAY) if f.color.ndim == 3 else f.color
        previous, self.previous = self.previous, (stamp_ns, gray)
        if previous is None or previous[1].shape != gray.shape:
            return None
        dt = (stamp_ns - previous[0]) / 1e9
        if not 0 < dt <= FLOW_MAX_GAP_S:
            return None
        return *torso_shift(previous[1], gray, np.array([m.box for m in ms], float).reshape(-1, 4)), dt

    def _across(self, ms: list[Measurement], shifts: np.ndarray, spreads: np.ndarray, dt: float, f: FusedFrame) -> None:
        assert self.cfg.flow_sigma_px is not None
        k = f.intrinsics
        for m, du, spread in zip(ms, shifts, spreads):
            if m.position_m is None or not np.isfinite(du) or not np.isfinite(spread):  # a NaN spread: no flow
                continue
            now = box_bearing(m.box, k, self.pose)
            before = box_bearing(m.box - np.array([du, 0.0, 0.0, 0.0]), k, self.pose)
            if now is None or before is None:
                continue
            rate = float(np.arctan2(before[0] * now[1] - before[1] * now[0], before @ now)) / dt
            r = float(np.hypot(*(m.position_m[:2] - self.pose.origin[:2])))
            sigma = FLOW_SIGMA_FLOOR_MPS + r * (self.cfg.flow_sigma_px + FLOW_SPREAD_WEIGHT * spread) / k.fx / dt
            m.across_velocity = VelocityReading(np.array([-now[1], now[0]]), rate * r, sigma)
