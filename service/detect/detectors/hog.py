"""OpenCV's HOG people detector: the RGB detector that needs no weights (it ships in OpenCV)."""

from __future__ import annotations

import cv2
import numpy as np

from service.detect.detectors.detections import Detections
from service.detect.measurement.boxes import nms


class HogDetector:
    def __init__(self, score_threshold: float = 0.3, nms_iou: float = 0.45, scale: float = 1.05) -> None:
        self.hog = cv2.HOGDescriptor()
        self.hog.setSVMDetector(np.asarray(cv2.HOGDescriptor.getDefaultPeopleDetector(), np.float32))
        self.score_threshold, self.nms_iou, self.scale = score_threshold, nms_iou, scale

    def detect(self, image: np.ndarray) -> Detections:
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        rects, weights = self.hog.detectMultiScale(gray, winStride=(8, 8), padding=(8, 8), scale=self.scale)
        if len(rects) == 0:
            return Detections.empty()
        boxes = np.asarray(rects, float).reshape(-1, 4)
        # HOG windows carry a margin around the person (64x128 for a ~40x100 body): trim it.
        boxes = boxes + boxes[:, [2, 3, 2, 3]] * np.array([0.14, 0.06, -0.28, -0.1])
        # SVM margins are unbounded; squash them to 0..1 so they read like the other detectors' scores.
        scores = 1.0 / (1.0 + np.exp(-1.5 * (np.asarray(weights, float).ravel())))
        keep = scores >= self.score_threshold
        boxes, scores = boxes[keep], scores[keep]
        idx = nms(boxes, scores, self.nms_iou)
        return Detections(boxes[idx], scores[idx])
