"""Unified images: the paper's ways of putting thermal and RGB into one detector input.

Forms
-----
``gray:W``  (1 - W) * gray(RGB) + W * thermal, uint8 [H, W]        W in 0.1 .. 0.9
``color:W`` (1 - W) * RGB + W * thermal on every channel, uint8 [H, W, 3]
``rgbt``    B, G, thermal stacked, uint8 [H, W, 3] (R replaced by thermal)
``rgbdt``   gray(RGB), depth, thermal stacked, uint8 [H, W, 3]
``rgbt:gray``, ``rgbdt:gray``   the grayscale of those stacks, uint8 [H, W]
``rgb``, ``depth``, ``thermal``  the raw sensor images (depth and thermal as 8-bit, thermal colour-mapped)
``thermal:gray``                 thermal as 8-bit grayscale
``none``    no unified image

With weights 0.1 to 0.9 these are the paper's 26 forms (section IV-A): 11 colour and 11 grayscale
unifications, the three raw sensor images, and the grayscale thermal image.

Thermal enters as 8-bit over a fixed °C window (``T_MIN_C`` .. ``T_MAX_C``), NaN as 0, so a
unified image means the same thing from frame to frame (no per-frame stretch).
"""

from __future__ import annotations

import cv2
import numpy as np

from service.config.forms import Form

T_MIN_C = 15.0
T_MAX_C = 40.0
DEPTH_MAX_M = 8.0


def thermal_u8(thermal_c: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    if thermal_c is None:
        return np.zeros(shape, np.uint8)
    scale = 255.0 / (T_MAX_C - T_MIN_C)
    # NaN comes out 0 (OpenCV's saturating cast, tested in tests/test_fusion.py): no copy with
    # NaN replaced first, which cost as much as the conversion did, 0.5 ms a 640x480 frame
    result: np.ndarray = cv2.convertScaleAbs(thermal_c, alpha=scale, beta=-T_MIN_C * scale)
    return result


def unify(form: Form, color: np.ndarray, thermal_c: np.ndarray | None, depth_m: np.ndarray | None = None) -> np.ndarray | None:
    """Build the unified image of ``form`` from BGR8 colour, °C thermal (NaN outside) and depth (m)."""
    if form.kind == "none":
        return None
    h, w = color.shape[:2]
    t8 = thermal_u8(thermal_c, (h, w))
    if form.kind == "gray":
        gray = cv2.cvtColor(color, cv2.COLOR_BGR2GRAY)
        return cv2.addWeighted(gray, 1.0 - form.weight, t8, form.weight, 0.0)
    if form.kind == "color":
        t3 = cv2.cvtColor(t8, cv2.COLOR_GRAY2BGR)
        return cv2.addWeighted(color, 1.0 - form.weight, t3, form.weight, 0.0)
    if form.kind == "rgb":
        return color
    if form.kind == "thermal":
        return t8 if form.grayscale else cv2.applyColorMap(t8, cv2.COLORMAP_INFERNO)
    if depth_m is None:
        d8 = np.zeros((h, w), np.uint8)
    else:
        d8 = cv2.convertScaleAbs(np.nan_to_num(depth_m, nan=0.0), alpha=255.0 / DEPTH_MAX_M)
    if form.kind == "depth":
        return d8
    if form.kind == "rgbt":
        out = color.copy()
        out[:, :, 2] = t8
    else:
        out = cv2.merge([cv2.cvtColor(color, cv2.COLOR_BGR2GRAY), d8, t8])
    return cv2.cvtColor(out, cv2.COLOR_BGR2GRAY) if form.grayscale else out
