"""What every detector returns, and what an image detector is."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass
class Detections:
    boxes: np.ndarray  # [N, 4] xywh, image pixels
    scores: np.ndarray  # [N]

    @staticmethod
    def empty() -> Detections:
        return Detections(np.zeros((0, 4)), np.zeros(0))

    def __len__(self) -> int:
        return int(self.scores.shape[0])


class ImageDetector(Protocol):
    """A person detector on one BGR (or gray) image: the ONNX models, OpenCV's HOG."""

    def detect(self, image: np.ndarray) -> Detections: ...
