"""Where the simulated sensors sit and how they see. Base frame: x forward, y left, z up."""

from __future__ import annotations

import numpy as np

from schemas.messages import Intrinsics
from service.fusion.thermal_model import SIM_RIG, ThermalModel

CAMERA_HEIGHT_M = 1.0
RGB_SIZE = (640, 480)
RGB_INTRINSICS = Intrinsics(fx=420.0, fy=420.0, cx=319.5, cy=239.5)
THERMAL_SIZE = (320, 240)
THERMAL_MODEL: ThermalModel = SIM_RIG
TOF_SIZE = (352, 287)
TOF_INTRINSICS = Intrinsics(fx=230.0, fy=230.0, cx=175.5, cy=143.0)
LASER_HEIGHT_M = 0.30
RADAR_HEIGHT_M = CAMERA_HEIGHT_M


def base_to_optical(p: np.ndarray, height: float = CAMERA_HEIGHT_M) -> np.ndarray:
    """[..., 3] base-frame points (camera at (0, 0, height)) to the optical frame."""
    p = np.asarray(p, float)
    return np.stack([-p[..., 1], height - p[..., 2], p[..., 0]], axis=-1)


def optical_to_base(p: np.ndarray, height: float = CAMERA_HEIGHT_M) -> np.ndarray:
    p = np.asarray(p, float)
    return np.stack([p[..., 2], -p[..., 0], height - p[..., 1]], axis=-1)


def calibrations() -> dict[str, dict[str, float]]:
    """The true calibrations, as sim/truth carries them."""
    k = RGB_INTRINSICS
    return {
        "thermal": THERMAL_MODEL.to_dict(),
        "rgbd": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "height_m": CAMERA_HEIGHT_M},
        "radar": {"x_m": 0.0, "y_m": 0.0, "z_m": RADAR_HEIGHT_M, "yaw_rad": 0.0},
        "laser": {"x_m": 0.0, "y_m": 0.0, "z_m": LASER_HEIGHT_M, "yaw_rad": 0.0},
        "tof": {"fx": TOF_INTRINSICS.fx, "fy": TOF_INTRINSICS.fy, "cx": TOF_INTRINSICS.cx, "cy": TOF_INTRINSICS.cy},
    }
