"""An Orbbec frame as fusewatch's: colour in whichever format the camera streams as BGR8, depth
in the camera's units as millimetres."""

from __future__ import annotations

import cv2
import numpy as np


def color_bgr(data: np.ndarray, fmt: str, width: int, height: int) -> np.ndarray | None:
    """The colour frame's bytes in format FMT (OBFormat's name) as BGR8 [h, w, 3]; None for a
    format not handled (or a frame that is not its size: torn)."""
    raw = np.asarray(data, np.uint8).reshape(-1)
    if fmt == "MJPG":
        decoded = cv2.imdecode(raw, cv2.IMREAD_COLOR)
        return decoded if decoded is not None and decoded.shape[:2] == (height, width) else None
    channels = {"RGB": 3, "BGR": 3, "YUYV": 2}.get(fmt)
    if channels is None or raw.size != width * height * channels:
        return None
    image = raw.reshape(height, width, channels)
    if fmt == "RGB":
        return cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if fmt == "YUYV":
        return cv2.cvtColor(image, cv2.COLOR_YUV2BGR_YUY2)
    return image.copy()


def depth_mm(data: np.ndarray, width: int, height: int, scale_mm: float) -> np.ndarray | None:
    """Y16 depth in units of SCALE_MM millimetres as uint16 mm; None for a frame not its size."""
    raw = np.frombuffer(np.asarray(data, np.uint8).tobytes(), np.uint16)
    if raw.size != width * height:
        return None
    mm = raw.reshape(height, width) if scale_mm == 1.0 else np.round(raw.reshape(height, width) * scale_mm)
    return np.clip(mm, 0, 65535).astype(np.uint16)
