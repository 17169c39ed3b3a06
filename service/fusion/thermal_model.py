"""The paper's thermal -> RGB mapping (thermal-rgbd-fusion-human-detection.txt, section III).

The thermal image is rotated by the slope difference about its centre, magnified by the length
ratio, and placed at a horizontal and a vertical correction; the vertical correction depends on
the distance of what is seen, through the parallax of the two cameras' vertical baseline:

    p_rgb = m R(theta) (p_th - c_th) + m c_th + (h, v(d)),   v(d) = v_inf - c / d

with p in pixels (x right, y down), c_th the thermal image centre and d in metres.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class ThermalModel:
    rotation_rad: float  # slope difference: angle of a segment in RGB minus in thermal
    magnification: float  # RGB length / thermal length
    h_px: float  # horizontal correction
    v_inf_px: float  # vertical correction at infinite distance
    c_pxm: float  # parallax: v(d) = v_inf - c / d (px * m)
    thermal_width: int = 320
    thermal_height: int = 240

    @property
    def center(self) -> np.ndarray:
        return np.array([self.thermal_width / 2.0, self.thermal_height / 2.0])

    def v(self, d_m: np.ndarray | float) -> np.ndarray | float:
        return self.v_inf_px - self.c_pxm / d_m

    def linear(self) -> np.ndarray:
        """The 2x2 part: m R(theta)."""
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        return self.magnification * np.array([[c, -s], [s, c]])

    def offset(self, d_m: float) -> np.ndarray:
        """The translation at distance d: (I - R) m c_th ... folded into one vector."""
        a = self.linear()
        result: np.ndarray = -a @ self.center + self.magnification * self.center + np.array([self.h_px, self.v(d_m)])
        return result

    def affine(self, d_m: float) -> np.ndarray:
        """2x3 matrix mapping thermal pixels to RGB pixels for things at distance d."""
        return np.hstack([self.linear(), self.offset(d_m)[:, None]])

    def thermal_to_rgb(self, p_th: np.ndarray, d_m: np.ndarray | float) -> np.ndarray:
        p = np.atleast_2d(p_th).astype(float)
        a = self.linear()
        base = (p - self.center) @ a.T + self.magnification * self.center
        d = np.broadcast_to(np.asarray(d_m, float), (p.shape[0],))
        result: np.ndarray = base + np.stack([np.full_like(d, self.h_px), self.v_inf_px - self.c_pxm / d], axis=1)
        return result

    def rgb_to_thermal(self, p_rgb: np.ndarray, d_m: np.ndarray | float) -> np.ndarray:
        p = np.atleast_2d(p_rgb).astype(float)
        d = np.broadcast_to(np.asarray(d_m, float), (p.shape[0],))
        shifted = p - np.stack([np.full_like(d, self.h_px), self.v_inf_px - self.c_pxm / d], axis=1)
        shifted -= self.magnification * self.center
        result: np.ndarray = shifted @ self._inverse.T + self.center
        return result

    @cached_property
    def _inverse(self) -> np.ndarray:
        return np.linalg.inv(self.linear())

    def at_size(self, width: int, height: int) -> ThermalModel:
        """The same camera at another resolution (the same field of view): its pixels are
        width / thermal_width of these, so the magnification onto RGB grows by the inverse."""
        scale = self.thermal_width / width
        return replace(self, magnification=self.magnification * scale, thermal_width=width, thermal_height=height)

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, float]) -> ThermalModel:
        return cls(rotation_rad=float(d["rotation_rad"]), magnification=float(d["magnification"]),
                   h_px=float(d["h_px"]), v_inf_px=float(d["v_inf_px"]), c_pxm=float(d["c_pxm"]),
                   thermal_width=int(d.get("thermal_width", 320)), thermal_height=int(d.get("thermal_height", 240)))


# The rig the simulator builds: a wide thermal camera (about the RGB camera's field) mounted
# 4.8 cm above it and rolled by 0.03 rad.
SIM_RIG = ThermalModel(rotation_rad=-0.03, magnification=1.96, h_px=6.0, v_inf_px=12.0, c_pxm=20.0)

# The paper's rig, Table 2 means; v(d) = v_inf - c / d fitted to its 50, 100 and 250 cm rows (eq. 2 as printed
# has a pole near 62 cm).
PAPER_TABLE2 = ThermalModel(rotation_rad=-0.050893, magnification=0.9721132, h_px=157.0132566,
                            v_inf_px=103.77, c_pxm=20.44)
