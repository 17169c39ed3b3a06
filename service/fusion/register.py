"""Registering thermal (°C) into the RGB frame, per pixel, with the depth-dependent correction.

For an RGB pixel p seen at distance d, the thermal pixel is (see :mod:`service.fusion.thermal_model`)

    q = A^-1 (p - (h, v_inf) - b) + c_th  +  (c / d) A^-1 (0, 1)

so q splits into a map that never changes (computed once) plus a fixed vector times 1/d. Each
frame costs a scale-add of 1/d into the two maps and one ``cv2.remap``.
"""

from __future__ import annotations

import cv2
import numpy as np

from service.fusion.thermal_model import ThermalModel


class Registrar:
    """Warps thermal images into a fixed RGB geometry.

    Parameters
    ----------
    model: the rig's thermal -> RGB mapping.
    rgb_size: (width, height) of the RGB frame.
    fallback_m: distance used where the depth image has no reading.
    step: 1 computes the map at every RGB pixel; 2 (default) at every other pixel and upsamples
        the result bilinearly. The thermal image has about half the RGB resolution, so step 2
        loses no thermal detail and costs a third as much.
    """

    def __init__(self, model: ThermalModel, rgb_size: tuple[int, int], fallback_m: float = 3.0, step: int = 2) -> None:
        if step not in (1, 2):
            raise ValueError(f"step must be 1 or 2, got {step}")
        self.model, self.size, self.step = model, rgb_size, step
        w, h = rgb_size
        gw, gh = (w + step - 1) // step, (h + step - 1) // step
        # Grid point i sits at RGB coordinate step*i + (step-1)/2, which is where cv2.resize
        # puts the source pixel when it upsamples by `step`.
        off = (step - 1) / 2.0
        u, v = np.meshgrid(np.arange(gw) * step + off, np.arange(gh) * step + off)
        p = np.stack([u.ravel(), v.ravel()], axis=1)
        inv = np.linalg.inv(model.linear())
        base = (p - np.array([model.h_px, model.v_inf_px]) - model.magnification * model.center) @ inv.T + model.center
        self.map_x0 = base[:, 0].reshape(gh, gw).astype(np.float32)
        self.map_y0 = base[:, 1].reshape(gh, gw).astype(np.float32)
        self.dir = (inv @ np.array([0.0, model.c_pxm])).astype(np.float32)  # per unit of 1/d
        self.fallback_inv = float(1.0 / fallback_m)
        self._mx = np.empty((gh, gw), np.float32)
        self._my = np.empty((gh, gw), np.float32)
        self._inv = np.empty((gh, gw), np.float32)

    def inverse_depth(self, depth_m: np.ndarray | None) -> np.ndarray:
        """1/d on the map grid, with the fallback where depth is NaN (everywhere, with no depth)."""
        if depth_m is None:
            self._inv.fill(self.fallback_inv)
            return self._inv
        d = depth_m[:: self.step, :: self.step] if self.step > 1 else depth_m
        np.divide(np.float32(1.0), d, out=self._inv)
        cv2.patchNaNs(self._inv, self.fallback_inv)
        return self._inv

    def maps(self, depth_m: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        inv = self.inverse_depth(depth_m)
        cv2.scaleAdd(inv, float(self.dir[0]), self.map_x0, self._mx)
        cv2.scaleAdd(inv, float(self.dir[1]), self.map_y0, self._my)
        return self._mx, self._my

    def warp(self, thermal_c: np.ndarray, depth_m: np.ndarray | None, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """Thermal °C [h_t, w_t] -> °C in the RGB frame [H, W]; NaN outside the thermal field."""
        mx, my = self.maps(depth_m)
        out = cv2.remap(thermal_c, mx, my, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
        if self.step > 1:
            out = cv2.resize(out, self.size, interpolation=interpolation)
        return out
