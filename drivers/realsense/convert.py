"""RealSense frames (colour, and depth aligned to it in the device's depth units) as an RGBDFrame."""

from __future__ import annotations

import numpy as np

from schemas import RGBDFrame
from schemas.messages import Intrinsics


def realsense_frame(color_bgr: np.ndarray, depth_z16: np.ndarray, depth_scale_m: float, intrinsics: Intrinsics) -> RGBDFrame:
    """BGR8 colour, Z16 depth aligned to it, and the depth unit (m per count: 0.001 on most
    models, 0.0001 on a D405) -> RGBDFrame with depth in mm (0 = no reading)."""
    if depth_scale_m <= 0:
        raise ValueError(f"depth scale {depth_scale_m} m per count")
    if abs(depth_scale_m - 0.001) < 1e-9:
        depth = np.ascontiguousarray(depth_z16, np.uint16)
    else:
        mm = np.rint(depth_z16.astype(np.float32) * np.float32(depth_scale_m * 1000.0))
        depth = np.clip(mm, 0, 65535).astype(np.uint16)
    return RGBDFrame(color=np.ascontiguousarray(color_bgr), depth=depth, depth_encoding="mm", intrinsics=intrinsics)
