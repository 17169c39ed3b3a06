"""The detection step as a plain object: fused frame (+ radar targets) in, People out.

No Zenoh here, so tests and the benchmark drive it directly; the worker only feeds it.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from schemas import FusedFrame, LaserScan, People, Person, RadarTarget, RadarTargets
from schemas.messages import box4, vec3
from service.config import DetectWorker
from service.config.workers import AzimuthNoise
from service.detect.attributes import (
    LaserInImage,
    Measurement,
    VelocityReading,
    box_bearing,
    laser_in_image,
    laser_measure,
    measure,
)
from service.detect.boxes import covered, region_box
from service.detect.camera import CameraPose
from service.detect.depth_detector import DepthDetector
from service.detect.detections import Detections
from service.detect.factory import RgbDetector, rgb_detector
from service.detect.image_motion import torso_shift
from service.detect.laser_people import unboxed_legs
from service.detect.late import merge
from service.detect.panorama import bearing_of_box, detect_panorama
from service.detect.radar_assoc import associate
from service.detect.split import split_by_tracks
from service.detect.still_legs import both_legs_still
from service.detect.thermal_detector import ThermalDetector
from service.detect.tracker import Track, Tracker
from service.radar.frames import target_base_xyz

PUBLISH_COAST_S = 0.2  # a track missed for less than this is still published
RADAR_SCORE_PER_CELL = 0.1
RADAR_SCORE_PER_DB = 0.02  # above RADAR_STRONG_DB: one strong reflection counts as a few points
RADAR_STRONG_DB = 20.0
# A small array's angle is coarse (a 2x2 array resolves ~30°): a radar position is known to a few
# tenths of a metre across the beam, far less well than depth's (for following people) ...
RADAR_SIGMA_M = 0.2
RADAR_SIGMA_PER_M = 0.02
# ... but a moving target's place is good to 0.06-0.09 m along the line of sight: the speed filter
# takes it so (radar-only speed RMS 0.236 -> 0.229 m/s; how each constant here was chosen, on which
# seeds and against which held-out ones: docs/PERFORMANCE.md, "The detection pipeline's constants")
RADAR_ALONG_SIGMA_M = 0.08
RADAR_ACROSS_SIGMA_M = 0.02
# across the line of sight, the range times the azimuth's noise, which the echo sets (the radar's
# noise model, RadarTarget.azimuth_sigma_rad; these defaults where a recording's targets carry none)
DEFAULT_AZIMUTH_NOISE = AzimuthNoise()
# a radar-only person's Doppler velocity (bins 0.26 m/s wide; arms and legs move faster than the
# body): speed RMS 0.271 -> 0.224 m/s with it
RADIAL_SIGMA_MPS = 0.3
# ... and in the speed filter, a reading far off its velocity trusted less (Huber): 0.220 -> 0.216
SPEED_RADIAL_SIGMA_MPS = 0.15
# a radar target found only in the still part of the echo says its person stands: taken as a
# velocity of zero, so sure (speed RMS 0.289 -> 0.246, held out 0.285 -> 0.230)
STILL_TARGET_SIGMA_MPS = 0.5
# both legs still from one laser scan to the next (still_legs.py): camera-laser 0.240 -> 0.223
STILL_LEGS_SIGMA_MPS = 0.1
FLOW_MAX_GAP_S = 0.2  # frames further apart than this: a torso may have moved too far to follow
# a torso's shift is trusted to flow_sigma_px plus this many times how far its points disagree (an
# arm across it, a box half off its person): camera-laser speed RMS 0.169 -> 0.160 m/s
FLOW_SPREAD_WEIGHT = 3.0
FLOW_SIGMA_FLOOR_MPS = 0.05  # a torso sways a few centimetres as its person walks
LASER_PEOPLE_RANGE_M = 6.0  # legs further off than this are too few points to be sure of
HIDDEN_COVER = 0.8  # ... unless someone nearer, seen this frame, covers this much of its box
SPLIT_MIN_PIXELS = 200  # a person cut from a shared warm region has at least this many pixels
TEMPERATURE_READINGS = 7  # a person's temperature is the median of their last readings ...
TEMPERATURE_MEMORY_NS = 500_000_000  # ... of the last half second: one the camera no longer sees has none


@functools.lru_cache(maxsize=4)
def no_depth(shape: tuple[int, ...]) -> np.ndarray:
    """All NaN: what the measurements see of a colour-only camera's depth (read-only, shared)."""
    img = np.full(shape, np.nan, np.float32)
    img.flags.writeable = False
    return img


@dataclass
class Candidate:
    """One detection before it is measured."""

    box: np.ndarray  # xywh pixels
    score: float
    sources: list[str]
    region: np.ndarray | None = None  # flat pixel indices of the warm region, thermal detections
    exact: bool = False  # the region is exactly the person's (cut from a shared one)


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
    radar_xy: tuple[float, float] = (0.0, 0.0)  # where the radar is on the ground (base frame)
    # the sensors a person's record names in `sources` when they range or move them
    radar_name: str = "radar"
    laser_name: str = "laser"

    def __post_init__(self) -> None:
        self.thermal = ThermalDetector()
        self.depth = DepthDetector() if self.cfg.detector == "depth" else None
        self.rgb: RgbDetector | None = rgb_detector(self.cfg) if self.cfg.detector in ("onnx", "hog", "late") else None
        self.tracker = Tracker(min_hits=self.cfg.min_hits, timeout_s=self.cfg.track_timeout_s,
                               high_score=max(self.cfg.score_threshold, 0.5), low_score=min(self.cfg.score_threshold, 0.2),
                               jerk_sigma=self.cfg.jerk_sigma,
                               # radar alone: its Doppler reading steadies the velocity its coarse angles leave noisy
                               radial_sigma=RADIAL_SIGMA_MPS if self.cfg.detector == "radar" else None,
                               radar_xy=self.radar_xy, still_timeout_s=self.cfg.still_timeout_s,
                               speed_accel_sigma=self.cfg.speed_accel_sigma,
                               speed_radial_sigma=SPEED_RADIAL_SIGMA_MPS if self.cfg.detector == "radar" else None)
        self.times = StepTimes()
        self.last_detections: list[Candidate] = []  # this frame's, before tracking (peers' trackers are scored on them)
        self.last_measurements: list[Measurement] = []  # ... and as the tracker took them
        self._temps: dict[int, list[tuple[int, float]]] = {}  # per track: (stamp, reading) of the last few
        self._laser_used: LaserScan | None = None  # the scan the last frame's positions came from ...
        self._laser_reading = 0  # ... and its number
        self._laser_previous: LaserScan | None = None  # the scan before it (people standing hold still)
        # whether both legs held still, per person's beams, for the scan in use: a scan serves three
        # camera frames, and a person's beams are mostly the same on each
        self._legs_still: dict[bytes, bool] = {}
        self._previous_gray: tuple[int, np.ndarray] | None = None  # (stamp, image): the torsos' flow

    def detections(self, f: FusedFrame, stamp_ns: int, warm_c: float | None = None) -> list[Candidate]:
        """This frame's detections, per the configured detector (``warm_c``: the frame's warm threshold)."""
        thermal_det, regions, exact = Detections.empty(), list[np.ndarray](), list[bool]()
        if self.depth is not None:
            if f.depth_m is None:
                return []
            det, regions = self.depth.detect(f.depth_m, f.intrinsics, self.pose)
            return [Candidate(det.boxes[i], float(det.scores[i]), [self.rgb_name], regions[i], True) for i in range(len(det))]
        if self.cfg.detector in ("thermal", "late") and f.thermal_c is not None:
            thermal_det, _, regions = self.thermal.detect(f.thermal_c, f.depth_m, f.intrinsics, pose=self.pose,
                                                          warm_c=warm_c)
            thermal_det, regions, exact = self._split_merged(thermal_det, regions, f, stamp_ns)
        if self.rgb is None:
            return [Candidate(thermal_det.boxes[i], float(thermal_det.scores[i]), [self.thermal_name], regions[i], exact[i])
                    for i in range(len(thermal_det))]
        image = f.unified if (self.cfg.input == "fused" and f.unified is not None) else f.color
        rgb_det = self.rgb.detect(image) if f.bearing_rad is None else detect_panorama(self.rgb.detect, image,
                                                                                       self.cfg.nms_iou)
        if self.cfg.detector != "late":
            return [Candidate(rgb_det.boxes[i], float(rgb_det.scores[i]), [self.rgb_name]) for i in range(len(rgb_det))]
        return [Candidate(box, score, sources, regions[ia] if ia >= 0 else None, ia >= 0 and exact[ia])
                for box, score, sources, ia, _ in merge(thermal_det, rgb_det, (self.thermal_name, self.rgb_name))]

    def _laser(self, ms: list[Measurement], dets: list[Candidate], f: FusedFrame, laser: LaserScan) -> list[Measurement]:
        """Range and place from the laser for the boxes depth did not range; returns the people
        the laser sees where no box is (``laser_people``), measured the same way."""
        if laser is not self._laser_used:
            self._laser_previous, self._laser_used = self._laser_used, laser
            self._laser_reading += 1
            self._legs_still.clear()
        unranged = [m for m in ms if m.distance_m is None]
        want_legs = self.cfg.laser_people is not None and f.depth_m is None
        if not unranged and not want_legs:
            return []
        scan = laser_in_image(laser.ranges_m, laser.angle_min_rad, laser.angle_increment_rad, self.laser_pose,
                              self.pose, f.intrinsics)
        found = []
        if want_legs:
            boxes = np.array([c.box for c in dets], float).reshape(-1, 4)
            found = [Measurement(box=box, score=float(self.cfg.laser_people or 0.0), sources=[])
                     for _, box in unboxed_legs(scan, boxes, f.intrinsics, self.pose,
                                                (f.color.shape[1], f.color.shape[0]), LASER_PEOPLE_RANGE_M)]
        for m in unranged:
            self._laser_measure(m, scan, f)
        return [m for m in found if self._laser_measure(m, scan, f)]  # legs the laser no longer sees: no one

    def _laser_measure(self, m: Measurement, scan: LaserInImage, f: FusedFrame) -> bool:
        unsure = m.score < self.cfg.score_threshold
        if not laser_measure(m, scan, f.intrinsics, self.pose, f.color.shape[0], strict=unsure):
            return False
        m.sources.append(self.laser_name)
        m.position_reading = self._laser_reading
        if m.laser_beams is not None and self._legs_held_still(m.laser_beams):
            m.standing_sigma_mps = STILL_LEGS_SIGMA_MPS
        if unsure:  # the laser sees something where the box says a person stands: it may keep a
            # track going as a box at the threshold does, not start one
            m.score = self.cfg.score_threshold
        return True

    def _torso_shifts(self, f: FusedFrame, stamp_ns: int,
                      ms: list[Measurement]) -> tuple[np.ndarray, np.ndarray, float] | None:
        """How far each box's torso moved across the image since the last frame (image_motion.py),
        the spread of its points, and the time between the frames, with ``flow_sigma_px`` set;
        None for the first frame, or after a gap."""
        if self.cfg.flow_sigma_px is None or f.bearing_rad is not None:
            return None
        gray = cv2.cvtColor(f.color, cv2.COLOR_BGR2GRAY) if f.color.ndim == 3 else f.color
        previous, self._previous_gray = self._previous_gray, (stamp_ns, gray)
        if previous is None or previous[1].shape != gray.shape:
            return None
        dt = (stamp_ns - previous[0]) / 1e9
        if not 0 < dt <= FLOW_MAX_GAP_S:
            return None
        return *torso_shift(previous[1], gray, np.array([m.box for m in ms], float).reshape(-1, 4)), dt

    def _across_velocities(self, ms: list[Measurement], shifts: np.ndarray, spreads: np.ndarray, dt: float,
                           f: FusedFrame) -> None:
        """Each placed person's speed across the line of sight, from their torso's shift: the
        bearing's rate times the range."""
        assert self.cfg.flow_sigma_px is not None
        k = f.intrinsics
        for m, du, spread in zip(ms, shifts, spreads):
            if m.position_m is None or not np.isfinite(du):
                continue
            now = box_bearing(m.box, k, self.pose)
            before = box_bearing(m.box - np.array([du, 0.0, 0.0, 0.0]), k, self.pose)
            if now is None or before is None:
                continue
            rate = float(np.arctan2(before[0] * now[1] - before[1] * now[0], before @ now)) / dt
            r = float(np.hypot(*(m.position_m[:2] - self.pose.origin[:2])))
            sigma = FLOW_SIGMA_FLOOR_MPS + r * (self.cfg.flow_sigma_px + FLOW_SPREAD_WEIGHT * spread) / k.fx / dt
            m.across_velocity = VelocityReading(np.array([-now[1], now[0]]), rate * r, sigma)

    def _legs_held_still(self, beams: np.ndarray) -> bool:
        """both_legs_still for the person on ``beams`` of the scan in use, once per scan."""
        key = beams.tobytes()
        if key not in self._legs_still:
            assert self._laser_used is not None  # _laser took it before measuring
            self._legs_still[key] = both_legs_still(beams, self._laser_used, self._laser_previous)
        return self._legs_still[key]

    def _split_merged(self, det: Detections, regions: list[np.ndarray], f: FusedFrame,
                      stamp_ns: int) -> tuple[Detections, list[np.ndarray], list[bool]]:
        """Warm regions holding two or more tracked people, cut into one per person (split.py)."""
        people = self.tracker.predicted_xy(stamp_ns)
        exact = [False] * len(regions)
        if people.shape[0] < 2 or not regions or f.depth_m is None:  # who is where needs depth
            return det, regions, exact
        boxes, scores, out, out_exact = [], [], [], []
        wid = f.depth_m.shape[1]
        for i, region in enumerate(regions):
            parts = split_by_tracks(region, f.depth_m, f.intrinsics, self.pose, people, SPLIT_MIN_PIXELS)
            if len(parts) > 1 and not all(self.thermal.person_sized(p, f.depth_m, f.intrinsics) for p in parts):
                parts = [region]  # a piece too small to be anyone: the region is one person after all
            if len(parts) < 2:
                boxes.append(det.boxes[i])
                scores.append(det.scores[i])
                out.append(region)
                out_exact.append(False)
                continue
            for part in parts:
                boxes.append(region_box(part, wid))
                scores.append(det.scores[i])
                out.append(part)
                out_exact.append(True)
        return Detections(np.array(boxes, float).reshape(-1, 4), np.array(scores, float)), out, out_exact

    def step(self, f: FusedFrame, stamp_ns: int, radar: RadarTargets | None = None,
             stale: list[str] | None = None, laser: LaserScan | None = None) -> People:
        t0 = time.perf_counter()
        # the thermal detector's warm threshold, once a frame, from the samples it takes (every
        # other pixel): for its mask, and for which readings are skin
        warm_c = self.thermal.warm_c(f.thermal_c[::2, ::2]) if f.thermal_c is not None else None
        dets = self.last_detections = self.detections(f, stamp_ns, warm_c)
        t1 = time.perf_counter()
        depth = f.depth_m if f.depth_m is not None else no_depth(f.color.shape[:2])
        ms: list[Measurement] = [
            measure(c.box, c.score, c.sources, depth, f.thermal_c, f.intrinsics, self.pose, c.region,
                    refine=c.region is not None, region_only=c.exact, warm_c=warm_c)
            for c in dets
        ]
        if f.depth_m is None:  # a camera with no depth: depth is not missing, it was never there
            for m in ms:
                m.degraded = [d for d in m.degraded if d != "depth"]
        added = self._laser(ms, dets, f, laser) if laser is not None else []
        if self.cfg.laser_confirms is not None:  # boxes kept for the laser to confirm that it did not
            ms = [m for m in ms if m.score >= self.cfg.score_threshold]
            added = [m for m in added if m.score >= self.cfg.score_threshold]
        # the flow of the boxes kept, not of those the laser did not confirm, nor of the people
        # it adds after them (a box drawn from legs is not on a torso)
        shifts = self._torso_shifts(f, stamp_ns, ms)
        if shifts is not None:
            self._across_velocities(ms, *shifts, f)
        ms += added
        if radar is not None and radar.targets:
            txy = target_base_xyz(radar.targets)[:, :2]
            for pi, ti in associate([m.ground_xy for m in ms], txy).items():
                ms[pi].sources.append(self.radar_name)
                ms[pi].radar_velocity_mps = radar.targets[ti].radial_velocity_mps
        t2 = time.perf_counter()
        self.last_measurements = ms
        tracks = self.tracker.update(ms, stamp_ns)
        people = [self._person(t, stamp_ns, stale or []) for t in _published(tracks)]
        for p in people:
            if f.bearing_rad is not None and p.bbox is not None:
                p.bearing_rad = bearing_of_box(p.bbox, f.bearing_rad)
            elif p.position_m is not None:
                p.bearing_rad = float(math.atan2(p.position_m[1], p.position_m[0]))
        live = {t.id for t in self.tracker.tracks}
        for tid in list(self._temps):
            if tid not in live:
                del self._temps[tid]
        t3 = time.perf_counter()
        self.times = StepTimes(t1 - t0, t2 - t1, t3 - t2)
        return People(people=people)

    def step_radar(self, targets: RadarTargets, stamp_ns: int, radar_name: str, stale: list[str] | None = None) -> People:
        """People from radar targets alone (the radar-only rig): each target a person candidate on
        the ground, tracked like any other; no image, so no boxes and no temperature."""
        t0 = time.perf_counter()
        ms = radar_measurements(targets, radar_name, self.cfg.score_threshold)
        t1 = time.perf_counter()
        tracks = self.tracker.update(ms, stamp_ns)
        # A person who stands still leaves a Doppler radar's point cloud: a track held where its
        # person stood is published for as long as it lives (as TI's gtrack does); one lost while
        # walking has left the field of view or is hidden, and goes as usual.
        people = [self._person(t, stamp_ns, stale or [], boxes=False) for t in tracks
                  if t.time_since_update_s <= PUBLISH_COAST_S or t.still]
        self.times = StepTimes(0.0, t1 - t0, time.perf_counter() - t1)
        return People(people=people)

    def _person(self, t: Track, stamp_ns: int, stale: list[str], boxes: bool = True) -> Person:
        m = t.last
        assert m is not None
        vel = t.velocity_at(stamp_ns)
        temp = None
        hist = self._temps.setdefault(t.id, [])
        if m.temperature_c is not None and t.time_since_update_s == 0.0:
            hist.append((stamp_ns, m.temperature_c))
            del hist[:-TEMPERATURE_READINGS]
        recent = sorted(c for s, c in hist if stamp_ns - s <= TEMPERATURE_MEMORY_NS)
        if recent:
            temp = float(recent[len(recent) // 2])  # a short median: one frame's glint does not move it
        speed = float(np.hypot(*vel)) if vel is not None else None
        position = m.position_m
        if position is not None and t.speed_kf is not None and m.position_sigma_m is not None:
            # a coarse place (a radar's angles, a laser on swinging legs): the steadier filter's,
            # which has averaged the readings' scatter away
            position = np.array([t.speed_kf.position[0], t.speed_kf.position[1], position[2]])
        elif position is not None and t.kf is not None and (t.time_since_update_s > 0 or m.position_reading is not None):
            # missed this frame, or placed by a reading slower than the frames: where the filter
            # says the person is now, not where they were
            position = np.array([t.kf.position[0], t.kf.position[1], position[2]])
        degraded = sorted(set(stale) | set(m.degraded))
        return Person(
            id=t.id, stamp_ns=stamp_ns, bbox=box4(t.box) if boxes else None, confidence=float(min(max(m.score, 0.0), 1.0)),
            sources=sorted(set(m.sources)), distance_m=m.distance_m,
            position_m=vec3(position) if position is not None else None,
            temperature_c=temp, temperature_pixels=m.temperature_pixels,
            velocity_mps=(float(vel[0]), float(vel[1])) if vel is not None else None, speed_mps=speed,
            heading_rad=float(math.atan2(vel[1], vel[0])) if vel is not None else None,
            image_velocity_pxps=(float(t.image_velocity[0]), float(t.image_velocity[1])) if boxes else None,
            radial_velocity_mps=m.radar_velocity_mps,
            age_s=max(0.0, (stamp_ns - t.first_ns) / 1e9), degraded=degraded,
        )


def radar_measurements(targets: RadarTargets, radar_name: str, min_score: float) -> list[Measurement]:
    """Radar targets as person candidates: position on the ground (base frame when the radar is
    mounted, else its own), range as distance, radial velocity. The score is a tenth of the points
    (cells) a target holds, plus a fiftieth of its SNR above 20 dB: with the tracker's
    thresholds, five points (or fewer, strong ones) can start a person and two can keep one
    going; a single weak point is as likely a reflection as a person."""
    out = []
    for t, xyz in zip(targets.targets, target_base_xyz(targets.targets)):
        score = float(min(RADAR_SCORE_PER_CELL * t.cells + RADAR_SCORE_PER_DB * max(t.snr_db - RADAR_STRONG_DB, 0.0), 0.95))
        if score < min(min_score, 0.2):
            continue
        out.append(Measurement(box=np.zeros(4), score=score, sources=[radar_name], distance_m=float(t.range_m),
                               position_m=xyz, radar_velocity_mps=float(t.radial_velocity_mps),
                               standing_sigma_mps=STILL_TARGET_SIGMA_MPS if t.still else None,
                               position_sigma_m=RADAR_SIGMA_M + RADAR_SIGMA_PER_M * float(t.range_m),
                               radar_sigma_m=None if t.still else _radar_sigma(t)))
    return out


def _radar_sigma(t: RadarTarget) -> tuple[float, float]:
    """A moving target's place noise (m) along the line of sight and across it, as the speed
    filter takes it: across, the range times its azimuth's noise at its SNR."""
    azimuth = t.azimuth_sigma_rad
    if azimuth is None:
        azimuth = float(DEFAULT_AZIMUTH_NOISE.at(np.array([t.snr_db]))[0])
    return RADAR_ALONG_SIGMA_M, RADAR_ACROSS_SIGMA_M + azimuth * float(t.range_m)


def _published(tracks: list[Track]) -> list[Track]:
    """Tracks seen this frame, and those missed for a moment (a detector blinks) unless they are
    hidden behind someone seen this frame: publishing both there would put a person where the
    sensors see none."""
    seen = [t for t in tracks if t.time_since_update_s == 0.0]
    out = []
    for t in tracks:
        if t.time_since_update_s == 0.0:
            out.append(t)
        elif t.time_since_update_s <= PUBLISH_COAST_S and not any(_hides(s, t) for s in seen):
            out.append(t)
    return out


def _hides(front: Track, back: Track) -> bool:
    """Whether ``front`` (seen) hides ``back`` (missed): nearer the camera, covering their box."""
    if front.last is None or back.last is None or front.last.distance_m is None or back.last.distance_m is None:
        return False
    return front.last.distance_m < back.last.distance_m and covered(back.box, front.box) >= HIDDEN_COVER
