"""Kinect v1 frames (libfreenect's RGB image and 11-bit depth) as an RGBDFrame."""

from __future__ import annotations

import numpy as np

from schemas import RGBDFrame
from schemas.messages import Intrinsics, KinectDepthModel

# The Kinect v1's colour camera (640x480): the values PCL and ROS's openni driver use.
KINECT_INTRINSICS = Intrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5)
RAW_MASK = 0x07FF  # 11-bit depth: libfreenect hands it in uint16


def kinect_frame(rgb: np.ndarray, depth: np.ndarray, registered: bool, model: KinectDepthModel | None = None,
                 intrinsics: Intrinsics = KINECT_INTRINSICS) -> RGBDFrame:
    """RGB8 [H, W, 3] and depth [H, W]: raw 11-bit values (published with MODEL, decoded by the
    consumer) or libfreenect's registered depth (mm, aligned to colour)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"the Kinect video frame is {rgb.shape}, not [H, W, 3] RGB")
    color = np.ascontiguousarray(rgb[:, :, ::-1])  # RGB -> BGR
    d = np.ascontiguousarray(depth, np.uint16)
    if registered:
        return RGBDFrame(color=color, depth=d, depth_encoding="mm", intrinsics=intrinsics)
    return RGBDFrame(color=color, depth=d & np.uint16(RAW_MASK), depth_encoding="kinect_raw",
                     kinect_model=model or KinectDepthModel(), intrinsics=intrinsics)
