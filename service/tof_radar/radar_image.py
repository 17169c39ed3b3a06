"""The ToF + radar early fusion of tof-radar-early-fusion-human-tracking.txt, section III-D, as
plain functions: the "radar image" (a Voronoi diagram of the radar targets' velocities, resized
to the ToF image and masked by its foreground) and the 3-channel image (depth, amplitude, radar).

The paper builds the diagram on the targets' x values only (rectangular regions, 100 times faster
than a full Voronoi diagram): each column of the image takes the velocity of the target nearest
to it in image x. That is one nearest-neighbour lookup per column.
"""

from __future__ import annotations

import cv2
import numpy as np

from schemas.messages import Intrinsics
from service.detect.measurement.camera import CameraPose

FORM = "tof-radar"  # the unified_form of the three-channel image (what `export --form` names it)
DIAGRAM_SIZE = 200  # the paper's 200x200 diagram
VELOCITY_SPAN_MPS = 2.0  # ±this maps onto 1..255; 0 is "no foreground"
DEPTH_SPAN_M = 6.0


def target_columns(base_xyz: np.ndarray, pose: CameraPose, k: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Image x of each radar target (base frame, [N, 3]) in the ToF camera, and which are in front."""
    if base_xyz.shape[0] == 0:
        return np.zeros(0), np.zeros(0, bool)
    opt = pose.to_optical(base_xyz)
    front = opt[:, 2] > 0.1
    u = k.fx * opt[:, 0] / np.where(front, opt[:, 2], 1.0) + k.cx
    return u, front


def voronoi_x(u: np.ndarray, values: np.ndarray, width: int, size: int = DIAGRAM_SIZE) -> np.ndarray:
    """The modified Voronoi diagram, float32 [size, size]: each column the value of the target
    whose image x (in an image ``width`` wide) is nearest; NaN with no target."""
    if u.size == 0:
        return np.full((size, size), np.nan, np.float32)
    cols = (np.arange(size, dtype=np.float64) + 0.5) * (width / size)
    nearest = np.argmin(np.abs(cols[:, None] - u[None, :]), axis=1)
    return np.broadcast_to(values[nearest].astype(np.float32), (size, size)).copy()


def radar_image(diagram: np.ndarray, foreground: np.ndarray) -> np.ndarray:
    """The diagram resized to the ToF image and masked by its foreground, uint8: 0 off the
    foreground (or without a target), else the velocity mapped onto 1..255 (128 = still)."""
    h, w = foreground.shape
    big = cv2.resize(diagram, (w, h), interpolation=cv2.INTER_NEAREST)
    scaled = np.clip(128.0 + big * (127.0 / VELOCITY_SPAN_MPS), 1.0, 255.0)
    out = np.where(foreground & np.isfinite(big), scaled, 0.0)
    return out.astype(np.uint8)


def three_channel(depth_m: np.ndarray, amplitude: np.ndarray, radar: np.ndarray) -> np.ndarray:
    """(depth, amplitude, radar image) as one uint8 [H, W, 3] image, the paper's network input."""
    d8 = cv2.convertScaleAbs(np.nan_to_num(depth_m, nan=0.0), alpha=255.0 / DEPTH_SPAN_M)
    amp = np.nan_to_num(amplitude, nan=0.0)
    scale = float(np.percentile(amp, 99)) or 1.0
    a8 = cv2.convertScaleAbs(amp, alpha=255.0 / scale)
    return np.dstack([d8, a8, radar])


def amplitude_bgr(amplitude: np.ndarray) -> np.ndarray:
    """The amplitude as an 8-bit grey image in three channels (what an image detector reads)."""
    amp = np.nan_to_num(amplitude, nan=0.0)
    a8 = cv2.convertScaleAbs(np.sqrt(amp), alpha=255.0 / (float(np.sqrt(np.percentile(amp, 99))) or 1.0))
    out: np.ndarray = cv2.cvtColor(a8, cv2.COLOR_GRAY2BGR)
    return out


def range_to_z(range_m: np.ndarray, k: Intrinsics) -> np.ndarray:
    """A ToF camera's range along each pixel's ray to depth along the optical axis."""
    h, w = range_m.shape
    u = (np.arange(w, dtype=np.float32) - np.float32(k.cx)) / np.float32(k.fx)
    v = (np.arange(h, dtype=np.float32) - np.float32(k.cy)) / np.float32(k.fy)
    scale = np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2)
    out: np.ndarray = (range_m / scale).astype(np.float32)
    return out
