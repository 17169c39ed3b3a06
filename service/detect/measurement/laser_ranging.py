"""The laser's part in measuring people: range and place for the boxes depth did not range, the
people its legs show where no box is, and whether a person's legs held still.

It keeps the scan in use and the one before it: a 10 Hz scan serves three 30 Hz camera frames,
and a person's beams are mostly the same on each.
"""

from __future__ import annotations

import numpy as np

from schemas import FusedFrame, LaserScan
from service.config import DetectWorker
from service.detect.detectors.configured import Candidate
from service.detect.detectors.laser_legs import unboxed_legs
from service.detect.measurement.camera import CameraPose
from service.detect.measurement.measure import LaserInImage, Measurement, ground_measure, laser_in_image, laser_measure
from service.detect.measurement.still_legs import both_legs_still

LASER_PEOPLE_RANGE_M = 6.0  # legs further off than this are too few points to be sure of
# both legs still from one laser scan to the next (still_legs.py): the person stands, to this
# (m/s; camera-laser speed RMS 0.240 -> 0.223, docs/PERFORMANCE.md)
STILL_LEGS_SIGMA_MPS = 0.1


class LaserRanging:
    def __init__(self, cfg: DetectWorker, pose: CameraPose, laser_pose: CameraPose, laser_name: str) -> None:
        self.cfg, self.pose, self.laser_pose, self.laser_name = cfg, pose, laser_pose, laser_name
        self.used: LaserScan | None = None  # the scan the last frame's positions came from ...
        self.reading = 0  # ... and its number
        self.previous: LaserScan | None = None  # the scan before it (people standing hold still)
        self.legs_still: dict[bytes, bool] = {}  # per person's beams, for the scan in use

    def __call__(self, ms: list[Measurement], dets: list[Candidate], f: FusedFrame,
                 laser: LaserScan) -> list[Measurement]:
        """Range and place from the laser for the boxes depth did not range; returns the people
        the laser sees where no box is (``laser_people``), measured the same way."""
        if laser is not self.used:
            self.previous, self.used = self.used, laser
            self.reading += 1
            self.legs_still.clear()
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
            self._measure(m, scan, f)
        return [m for m in found if self._measure(m, scan, f, sure_box=False)]  # legs it no longer sees: no one

    def _measure(self, m: Measurement, scan: LaserInImage, f: FusedFrame, sure_box: bool = True) -> bool:
        unsure = m.score < self.cfg.score_threshold
        if not laser_measure(m, scan, f.intrinsics, self.pose, f.color.shape[0], strict=unsure):
            # a box the detector is sure of keeps a place where the laser misses the person (a
            # leg behind another, out of its plane): from the image, said in ``degraded``
            if sure_box and not unsure and ground_measure(m, f.intrinsics, self.pose, f.color.shape[0]):
                m.degraded.append("laser")
            return False
        m.sources.append(self.laser_name)
        m.position_reading = self.reading
        if m.laser_beams is not None and self._held_still(m.laser_beams):
            m.standing_sigma_mps = STILL_LEGS_SIGMA_MPS
        if unsure:  # the laser sees something where the box says a person stands: it may keep a
            # track going as a box at the threshold does, not start one
            m.score = self.cfg.score_threshold
        return True

    def _held_still(self, beams: np.ndarray) -> bool:
        """both_legs_still for the person on ``beams`` of the scan in use, once per scan."""
        key = beams.tobytes()
        if key not in self.legs_still:
            assert self.used is not None  # taken before measuring
            self.legs_still[key] = both_legs_still(beams, self.used, self.previous)
        return self.legs_still[key]
