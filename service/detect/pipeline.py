"""The detection step as a plain object: fused frame (+ radar targets) in, People out.

No Zenoh here, so tests and the benchmark drive it directly; the worker only feeds it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from schemas import FusedFrame, LaserScan, People, Person, RadarTargets
from service.config import DetectWorker
from service.detect.attributes import Measurement, laser_measure, measure
from service.detect.camera import CameraPose
from service.detect.factory import RgbDetector, rgb_detector
from service.detect.late import merge
from service.detect.onnx_detector import Detections
from service.detect.radar_assoc import associate
from service.detect.thermal_detector import ThermalDetector
from service.detect.tracker import Track, Tracker

PUBLISH_COAST_S = 0.2  # a track missed for less than this is still published
HIDDEN_BEHIND_M = 0.5  # ... unless someone seen this frame stands this close: it is hidden behind them


@dataclass
class StepTimes:
    detect_s: float = 0.0
    attributes_s: float = 0.0
    track_s: float = 0.0


@dataclass
class DetectionPipeline:
    cfg: DetectWorker
    pose: CameraPose = field(default_factory=CameraPose)
    rgb_name: str = "rgbd"
    thermal_name: str = "thermal"
    laser_pose: CameraPose = field(default_factory=lambda: CameraPose(height_m=0.3))

    def __post_init__(self) -> None:
        self.thermal = ThermalDetector()
        self.rgb: RgbDetector | None = rgb_detector(self.cfg) if self.cfg.detector in ("onnx", "hog", "late") else None
        self.tracker = Tracker(min_hits=self.cfg.min_hits, timeout_s=self.cfg.track_timeout_s,
                               high_score=max(self.cfg.score_threshold, 0.5), low_score=min(self.cfg.score_threshold, 0.2),
                               jerk_sigma=self.cfg.jerk_sigma)
        self.times = StepTimes()
        self._temps: dict[int, list[float]] = {}

    def detections(self, f: FusedFrame) -> list[tuple[np.ndarray, float, list[str], np.ndarray | None]]:
        """(box, score, sources, warm region or None) for this frame, per the configured detector."""
        out: list[tuple[np.ndarray, float, list[str], np.ndarray | None]] = []
        thermal_det, regions = Detections.empty(), []
        use_thermal = self.cfg.detector in ("thermal", "late") and f.thermal_c is not None
        if use_thermal:
            thermal_det, _, regions = self.thermal.detect(f.thermal_c, f.depth_m, f.intrinsics)
        if self.rgb is None:
            return [(thermal_det.boxes[i], float(thermal_det.scores[i]), [self.thermal_name], regions[i])
                    for i in range(len(thermal_det))]
        image = f.unified if (self.cfg.input == "fused" and f.unified is not None) else f.color
        rgb_det = self.rgb.detect(image)
        if self.cfg.detector != "late":
            return [(rgb_det.boxes[i], float(rgb_det.scores[i]), [self.rgb_name], None) for i in range(len(rgb_det))]
        for box, score, sources, ia, _ in merge(thermal_det, rgb_det, (self.thermal_name, self.rgb_name)):
            out.append((box, score, sources, regions[ia] if ia >= 0 else None))
        return out

    def step(self, f: FusedFrame, stamp_ns: int, radar: RadarTargets | None = None,
             stale: list[str] | None = None, laser: LaserScan | None = None) -> People:
        t0 = time.perf_counter()
        dets = self.detections(f)
        t1 = time.perf_counter()
        ms: list[Measurement] = [
            measure(box, score, sources, f.depth_m, f.thermal_c, f.intrinsics, self.pose, region,
                    refine=region is not None)
            for box, score, sources, region in dets
        ]
        if laser is not None:
            for m in ms:
                if m.distance_m is None:
                    laser_measure(m, laser.ranges_m, laser.angle_min_rad, laser.angle_increment_rad, f.intrinsics,
                                  self.pose, self.laser_pose)
        if radar is not None and radar.targets:
            txy = np.array([t.base_xyz_m[:2] if t.base_xyz_m else t.xyz_m[:2] for t in radar.targets], float)
            for pi, ti in associate([m.ground_xy for m in ms], txy).items():
                ms[pi].sources.append("radar")
                ms[pi].radar_velocity_mps = radar.targets[ti].radial_velocity_mps
        t2 = time.perf_counter()
        tracks = self.tracker.update(ms, stamp_ns)
        people = [self._person(t, stamp_ns, stale or []) for t in _published(tracks)]
        live = {t.id for t in self.tracker.tracks}
        for tid in list(self._temps):
            if tid not in live:
                del self._temps[tid]
        t3 = time.perf_counter()
        self.times = StepTimes(t1 - t0, t2 - t1, t3 - t2)
        return People(people=people)

    def _person(self, t: Track, stamp_ns: int, stale: list[str]) -> Person:
        m = t.last
        assert m is not None
        vel = t.kf.velocity if t.kf is not None else None
        temp = None
        if m.temperature_c is not None and t.time_since_update_s == 0.0:
            hist = self._temps.setdefault(t.id, [])
            hist.append(m.temperature_c)
            del hist[:-7]
        if self._temps.get(t.id):
            h = sorted(self._temps[t.id])
            temp = float(h[len(h) // 2])  # a short median: one frame's glint does not move it
        speed = float(np.hypot(*vel)) if vel is not None else None
        position = m.position_m
        if position is not None and t.kf is not None and t.time_since_update_s > 0:
            # missed this frame: where the filter says the person is now, not where they were
            position = np.array([t.kf.position[0], t.kf.position[1], position[2]])
        degraded = sorted(set(stale) | set(m.degraded))
        return Person(
            id=t.id, stamp_ns=stamp_ns, bbox=tuple(float(v) for v in _box_now(t)), confidence=float(min(max(m.score, 0.0), 1.0)),
            sources=sorted(set(m.sources)), distance_m=m.distance_m,
            position_m=tuple(float(v) for v in position) if position is not None else None,
            temperature_c=temp, temperature_pixels=m.temperature_pixels,
            velocity_mps=(float(vel[0]), float(vel[1])) if vel is not None else None, speed_mps=speed,
            heading_rad=float(math.atan2(vel[1], vel[0])) if vel is not None else None,
            image_velocity_pxps=(float(t.image_velocity[0]), float(t.image_velocity[1])),
            radial_velocity_mps=m.radar_velocity_mps,
            age_s=max(0.0, (stamp_ns - t.first_ns) / 1e9), degraded=degraded,
        )


def _published(tracks: list[Track]) -> list[Track]:
    """Tracks seen this frame, and those missed for a moment (a detector blinks) unless they are
    hidden behind someone seen this frame: publishing both there would put two people where the
    sensors see one."""
    seen = [t for t in tracks if t.time_since_update_s == 0.0]
    seen_xy = np.array([t.kf.position for t in seen if t.kf is not None]).reshape(-1, 2)
    out = []
    for t in tracks:
        if t.time_since_update_s == 0.0:
            out.append(t)
        elif t.time_since_update_s <= PUBLISH_COAST_S:
            if t.kf is not None and seen_xy.size and np.hypot(*(seen_xy - t.kf.position).T).min() < HIDDEN_BEHIND_M:
                continue
            out.append(t)
    return out


def _box_now(t: Track) -> np.ndarray:
    """The track's box, moved on by its image-plane motion while it is missed."""
    if t.time_since_update_s <= 0:
        return t.box
    box = t.box.copy()
    box[:2] += t.image_velocity * t.time_since_update_s
    return box
