"""Building the configured detector(s), once."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from service.config import DetectWorker
from service.detect.detectors.detections import Detections
from service.detect.detectors.hog import HogDetector
from service.detect.detectors.onnx import OnnxDetector


@dataclass
class RgbDetector:
    name: str
    impl: OnnxDetector | HogDetector

    def detect(self, image: np.ndarray) -> Detections:
        return self.impl.detect(image)


def rgb_detector(dc: DetectWorker) -> RgbDetector:
    """The image detector: the ONNX model when one is configured, else OpenCV's HOG."""
    if dc.model:
        threads = dc.threads or len(os.sched_getaffinity(0))  # the CPUs placement gave this process
        return RgbDetector("rgb", OnnxDetector(dc.model, dc.input_size, kept_score(dc), dc.nms_iou, threads,
                                               dc.providers))
    return RgbDetector("rgb", HogDetector(kept_score(dc), dc.nms_iou))


def kept_score(dc: DetectWorker) -> float:
    """The lowest score the image detector keeps: the threshold, or lower where a laser may confirm."""
    if dc.laser_confirms is not None and dc.laser:
        return min(dc.score_threshold, dc.laser_confirms)
    return dc.score_threshold
