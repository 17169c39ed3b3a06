"""The configured detector on one fused frame: person candidates, each with its warm region.

``thermal``, ``onnx`` / ``hog`` (on the colour or unified image, or on tiles of a panorama),
``late`` (both, merged by box and score), ``depth`` (upright person-sized clusters) or
``camera`` (the boxes the camera's own network sent with the frame). A warm
region that holds two or more tracked people is cut into one per person (split.py), so the
tracker's prediction of where people are comes in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from schemas import FusedFrame
from service.config import DetectWorker
from service.detect.detectors.depth import DepthDetector
from service.detect.detectors.detections import Detections
from service.detect.detectors.factory import RgbDetector, rgb_detector
from service.detect.detectors.late_fusion import merge
from service.detect.detectors.panorama_tiles import detect_panorama
from service.detect.detectors.thermal import ThermalDetector
from service.detect.measurement.boxes import region_box
from service.detect.measurement.camera import CameraPose
from service.detect.measurement.split import split_by_tracks

SPLIT_MIN_PIXELS = 200  # a person cut from a shared warm region has at least this many pixels


@dataclass
class Candidate:
    box: np.ndarray  # xywh pixels
    score: float
    sources: list[str]
    region: np.ndarray | None = None  # flat pixel indices of the warm region, thermal detections
    exact: bool = False  # the region is exactly the person's (cut from a shared one)


class ConfiguredDetector:
    """The detector ``cfg.detector`` names; ``predicted(stamp_ns)`` is where the tracked people
    are expected (base-frame xy), for cutting shared warm regions."""

    def __init__(self, cfg: DetectWorker, pose: CameraPose, rgb_name: str, thermal_name: str,
                 predicted: Callable[[int], np.ndarray]) -> None:
        self.cfg, self.pose, self.rgb_name, self.thermal_name, self.predicted = cfg, pose, rgb_name, thermal_name, predicted
        self.thermal = ThermalDetector()
        self.depth = DepthDetector() if cfg.detector == "depth" else None
        self.rgb: RgbDetector | None = rgb_detector(cfg) if cfg.detector in ("onnx", "hog", "late") else None

    def __call__(self, f: FusedFrame, stamp_ns: int, warm_c: float | None = None) -> list[Candidate]:
        """This frame's candidates (``warm_c``: the frame's warm threshold)."""
        thermal_det, regions, exact = Detections.empty(), list[np.ndarray](), list[bool]()
        if self.cfg.detector == "camera":  # the camera's own network: its boxes came with the frame
            boxes = f.detections if f.detections is not None else np.zeros((0, 5), np.float32)
            keep = boxes[:, 4] >= self.cfg.score_threshold
            return [Candidate(b[:4].astype(float), float(b[4]), [self.rgb_name]) for b in boxes[keep]]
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

    def _split_merged(self, det: Detections, regions: list[np.ndarray], f: FusedFrame,
                      stamp_ns: int) -> tuple[Detections, list[np.ndarray], list[bool]]:
        """Warm regions holding two or more tracked people, cut into one per person (split.py)."""
        people = self.predicted(stamp_ns)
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
                parts, cut = [region], False
            else:
                cut = True
            for part in parts:
                boxes.append(region_box(part, wid) if cut else det.boxes[i])
                scores.append(det.scores[i])
                out.append(part)
                out_exact.append(cut)
        return Detections(np.array(boxes, float).reshape(-1, 4), np.array(scores, float)), out, out_exact
