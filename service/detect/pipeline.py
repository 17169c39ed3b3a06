"""The detection worker's work as plain objects: frames (or radar targets) in, People out.

Two ways people are found, chosen once, by ``people_finder``:

- ``ImagePeople``: a fused frame through a short sequence of stages, each with one job and its own
  state: the configured detector (detectors/configured.py), measurement of each candidate
  (measurement/measure.py), the laser's ranging (measurement/laser_ranging.py), the torsos' flow
  (measurement/torso_flow.py), the radar's velocities (measurement/radar_targets.py), tracking
  (tracking/tracker.py) and the records published (tracking/records.py).
- ``RadarPeople`` (the radar-only rig): each radar target a candidate on the ground, tracked the
  same way, the Doppler reading steadying the velocity the coarse angles leave noisy.

No Zenoh here: the worker feeds them, tests and the benchmarks drive them directly.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import numpy as np

from schemas import FusedFrame, LaserScan, People, RadarTargets
from service.config import DetectWorker
from service.detect.detectors.configured import Candidate, ConfiguredDetector
from service.detect.detectors.factory import RgbDetector
from service.detect.detectors.panorama_tiles import bearing_of_box
from service.detect.measurement.camera import CameraPose
from service.detect.measurement.laser_ranging import LaserRanging
from service.detect.measurement.measure import Measurement, measure
from service.detect.measurement.radar_targets import attach_radar, radar_measurements
from service.detect.measurement.torso_flow import TorsoFlow
from service.detect.tracking.records import PeopleRecords, published, published_radar_only
from service.detect.tracking.tracker import Tracker

# A radar-only person's Doppler velocity, trusted to this (m/s; its bins are 0.26 m/s wide, and
# arms and legs move faster than the body): speed RMS 0.271 -> 0.224 m/s with it ...
RADIAL_SIGMA_MPS = 0.3
# ... and in the speed filter, a reading far off its velocity trusted less (Huber): 0.220 -> 0.216
SPEED_RADIAL_SIGMA_MPS = 0.15


@functools.lru_cache(maxsize=4)
def no_depth(shape: tuple[int, ...]) -> np.ndarray:
    """An all-NaN depth image (read-only, shared): a camera with no depth measures nothing by it."""
    out = np.full(shape, np.nan, np.float32)
    out.setflags(write=False)
    return out


@dataclass
class StepTimes:
    detect_s: float = 0.0
    attributes_s: float = 0.0
    track_s: float = 0.0


def tracker_for(cfg: DetectWorker, radar_xy: tuple[float, float] = (0.0, 0.0)) -> Tracker:
    """The tracker of the configuration: with radar alone, its Doppler readings steady the velocity."""
    radar_only = cfg.detector == "radar"
    return Tracker(min_hits=cfg.min_hits, timeout_s=cfg.track_timeout_s,
                   high_score=max(cfg.score_threshold, 0.5), low_score=min(cfg.score_threshold, 0.2),
                   jerk_sigma=cfg.jerk_sigma, radial_sigma=RADIAL_SIGMA_MPS if radar_only else None,
                   radar_xy=radar_xy, still_timeout_s=cfg.still_timeout_s, speed_accel_sigma=cfg.speed_accel_sigma,
                   speed_radial_sigma=SPEED_RADIAL_SIGMA_MPS if radar_only else None)


class ImagePeople:
    """People in fused frames. ``rgb_name`` / ``thermal_name`` / ``radar_name`` / ``laser_name``:
    the sensors a person's record names in ``sources`` when they see, range or move them."""

    def __init__(self, cfg: DetectWorker, pose: CameraPose | None = None, rgb_name: str = "rgbd",
                 thermal_name: str = "thermal", laser_pose: CameraPose | None = None,
                 radar_xy: tuple[float, float] = (0.0, 0.0), radar_name: str = "radar", laser_name: str = "laser") -> None:
        self.cfg, self.pose, self.radar_name = cfg, pose or CameraPose(), radar_name
        self.tracker = tracker_for(cfg, radar_xy)
        self.detector = ConfiguredDetector(cfg, self.pose, rgb_name, thermal_name, self.tracker.predicted_xy)
        self.laser = LaserRanging(cfg, self.pose, laser_pose or CameraPose(height_m=0.3), laser_name)
        self.flow = TorsoFlow(cfg, self.pose)
        self.records = PeopleRecords()
        self.times = StepTimes()
        self.last_detections: list[Candidate] = []  # this frame's, before tracking (peers' trackers are scored on them)
        self.last_measurements: list[Measurement] = []  # ... and as the tracker took them

    @property
    def rgb(self) -> RgbDetector | None:
        return self.detector.rgb

    def people(self, f: FusedFrame, stamp_ns: int, radar: RadarTargets | None = None,
               stale: list[str] | None = None, laser: LaserScan | None = None) -> People:
        t0 = time.perf_counter()
        # the thermal detector's warm threshold, once a frame, from the samples it takes (every
        # other pixel): for its mask, and for which readings are skin
        warm_c = self.detector.thermal.warm_c(f.thermal_c[::2, ::2]) if f.thermal_c is not None else None
        dets = self.last_detections = self.detector(f, stamp_ns, warm_c)
        t1 = time.perf_counter()
        ms = self.last_measurements = self._measure(f, stamp_ns, dets, warm_c, radar, laser)
        t2 = time.perf_counter()
        tracks = self.tracker.update(ms, stamp_ns)
        people = [self.records.person(t, stamp_ns, stale or []) for t in published(tracks)]
        for p in people:
            if f.bearing_rad is not None and p.bbox is not None:
                p.bearing_rad = bearing_of_box(p.bbox, f.bearing_rad)
            elif p.position_m is not None:
                p.bearing_rad = float(math.atan2(p.position_m[1], p.position_m[0]))
        self.records.forget_all_but(t.id for t in self.tracker.tracks)
        self.times = StepTimes(t1 - t0, t2 - t1, time.perf_counter() - t2)
        return People(people=people)

    def _measure(self, f: FusedFrame, stamp_ns: int, dets: list[Candidate], warm_c: float | None,
                 radar: RadarTargets | None, laser: LaserScan | None) -> list[Measurement]:
        """Each candidate measured by depth and thermal, then by the laser, the torso's flow and
        the radar; with the people the laser sees where no box is."""
        depth = f.depth_m if f.depth_m is not None else no_depth(f.color.shape[:2])
        ms = [measure(c.box, c.score, c.sources, depth, f.thermal_c, f.intrinsics, self.pose, c.region,
                      refine=c.region is not None, region_only=c.exact, warm_c=warm_c) for c in dets]
        if f.depth_m is None:  # a camera with no depth: depth is not missing, it was never there
            for m in ms:
                m.degraded = [d for d in m.degraded if d != "depth"]
        added = self.laser(ms, dets, f, laser) if laser is not None else []
        if self.cfg.laser_confirms is not None:  # boxes kept for the laser to confirm that it did not
            ms = [m for m in ms if m.score >= self.cfg.score_threshold]
            added = [m for m in added if m.score >= self.cfg.score_threshold]
        # the flow of the boxes kept, not of those the laser did not confirm, nor of the people
        # it adds after them (a box drawn from legs is not on a torso)
        self.flow(f, stamp_ns, ms)
        ms += added
        if radar is not None:
            attach_radar(ms, radar, self.radar_name)
        return ms


class RadarPeople:
    """People from radar targets alone (the radar-only rig): each target a person candidate on
    the ground, tracked like any other; no image, so no boxes and no temperature."""

    def __init__(self, cfg: DetectWorker, radar_name: str = "radar", radar_xy: tuple[float, float] = (0.0, 0.0)) -> None:
        self.cfg, self.radar_name = cfg, radar_name
        self.tracker = tracker_for(cfg, radar_xy)
        self.records = PeopleRecords()
        self.times = StepTimes()
        self.last_measurements: list[Measurement] = []

    def people(self, targets: RadarTargets, stamp_ns: int, stale: list[str] | None = None) -> People:
        t0 = time.perf_counter()
        ms = self.last_measurements = radar_measurements(targets, self.radar_name, self.cfg.score_threshold)
        t1 = time.perf_counter()
        tracks = self.tracker.update(ms, stamp_ns)
        people = [self.records.person(t, stamp_ns, stale or [], boxes=False) for t in published_radar_only(tracks)]
        self.records.forget_all_but(t.id for t in self.tracker.tracks)
        self.times = StepTimes(0.0, t1 - t0, time.perf_counter() - t1)
        return People(people=people)


def people_finder(cfg: DetectWorker, pose: CameraPose, rgb_name: str, thermal_name: str, laser_pose: CameraPose,
                  radar_xy: tuple[float, float], radar_name: str, laser_name: str) -> ImagePeople | RadarPeople:
    """The one place the radar-only mode is decided: ``detector = "radar"`` finds people in radar
    targets alone, every other detector in fused frames."""
    if cfg.detector == "radar":
        return RadarPeople(cfg, radar_name, radar_xy)
    return ImagePeople(cfg, pose, rgb_name, thermal_name, laser_pose, radar_xy, radar_name, laser_name)
