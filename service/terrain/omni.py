"""Omnidirectional (catadioptric) camera models: where a ray of the world lands in the mirror image.

Three ways to know a mirror camera: its mirror circle alone (centre and inner/outer radii, a
parabolic mirror, the paper's eqs. (1)-(4)), Scaramuzza's OCamCalib polynomial, and Mei's unified
model. Each says ``project(rays)``: unit rays (x, y, z) in the camera frame, z along the mirror's
axis, to image pixels (col, row), so one unwrapper (panorama.py) serves them all.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from service.errors import CalibrationError


class OmniModel(Protocol):
    @property
    def centre(self) -> tuple[float, float]:
        """(col, row) where the mirror's axis lands."""
        ...

    def project(self, rays: np.ndarray) -> np.ndarray:
        """(..., 3) rays -> (..., 2) pixels (col, row)."""
        ...


def rays(azimuth: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    """Unit rays for azimuth (about the mirror axis) and elevation (from the plane across the
    axis, towards +z), broadcast together."""
    az, el = np.broadcast_arrays(azimuth, elevation)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


@dataclass(frozen=True)
class ParabolicMirror:
    """A mirror known only by its circle in the image (the paper's O-D geometry, eqs. (1)-(4)).

    A pixel at radius r from the centre sees pitch phi = atan2(r, -z) with z = (r^2 - h^2) / 2h
    (eq. 4; phi is 0 straight down and 90 deg at the horizon, so atan2 of eq. 3 with the sign
    that makes it so): the parabolic mirror, whose closed form is r = h tan(phi / 2). ``h`` is
    the horizon circle's radius; bearing is theta = atan2(x, y) of eq. (2).
    """

    centre: tuple[float, float]
    inner_px: float
    outer_px: float
    h_px: float

    def project(self, rays: np.ndarray) -> np.ndarray:
        x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
        pitch = np.arctan2(np.hypot(x, y), -z)  # 0 looking straight down the axis
        r = self.h_px * np.tan(np.clip(pitch, 0.0, np.pi * 0.999) / 2)
        theta = np.arctan2(x, y)
        return np.stack([self.centre[0] + r * np.sin(theta), self.centre[1] + r * np.cos(theta)], axis=-1)

    def pitch(self, radius_px: np.ndarray) -> np.ndarray:
        """Eqs. (3)-(4): the pitch phi (rad, 0 straight down) of the pixels at these radii."""
        r = np.asarray(radius_px, float)
        z = (r**2 - self.h_px**2) / (2 * self.h_px)
        return np.asarray(np.arctan2(r, -z))


@dataclass(frozen=True)
class OCamModel:
    """Scaramuzza's OCamCalib model: ``ss`` (cam2world, rho -> z) and ``invpol`` (world2cam,
    theta -> rho) polynomials in increasing powers, centre (row, col) and affine c, d, e."""

    ss: tuple[float, ...]
    invpol: tuple[float, ...]
    xc: float  # centre row
    yc: float  # centre column
    c: float
    d: float
    e: float
    width: int
    height: int
    offset: tuple[float, float] = (0.0, 0.0)  # (col, row) of the calibrated image's corner in the frame

    @property
    def centre(self) -> tuple[float, float]:
        return self.yc + self.offset[0], self.xc + self.offset[1]

    def project(self, rays: np.ndarray) -> np.ndarray:
        x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
        norm = np.maximum(np.hypot(x, y), 1e-12)
        rho = np.polynomial.polynomial.polyval(np.arctan(z / norm), self.invpol)
        u, v = x / norm * rho, y / norm * rho
        row = u * self.c + v * self.d + self.xc
        col = u * self.e + v + self.yc
        return np.stack([col + self.offset[0], row + self.offset[1]], axis=-1)


@dataclass(frozen=True)
class MeiModel:
    """Mei's unified model: a unit sphere shifted by xi, radial-tangential distortion (k1, k2,
    p1, p2), then the camera matrix K (with skew)."""

    k: tuple[tuple[float, float, float], ...]
    dist: tuple[float, float, float, float]
    xi: float
    offset: tuple[float, float] = (0.0, 0.0)

    @property
    def centre(self) -> tuple[float, float]:
        return self.k[0][2] + self.offset[0], self.k[1][2] + self.offset[1]

    def project(self, rays: np.ndarray) -> np.ndarray:
        s = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
        den = s[..., 2] + self.xi
        mx, my = s[..., 0] / den, s[..., 1] / den
        k1, k2, p1, p2 = self.dist
        r2 = mx * mx + my * my
        radial = 1 + k1 * r2 + k2 * r2 * r2
        xd = mx * radial + 2 * p1 * mx * my + p2 * (r2 + 2 * mx * mx)
        yd = my * radial + p1 * (r2 + 2 * my * my) + 2 * p2 * mx * my
        (fx, skew, cx), (_, fy, cy), _ = self.k
        return np.stack([fx * xd + skew * yd + cx + self.offset[0], fy * yd + cy + self.offset[1]], axis=-1)


def _numbers(text: str) -> list[float]:
    return [float(t) for t in re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", text)]


def _yaml_lists(path: Path) -> dict[str, list[float]]:
    """``key: [n, n, ...]`` entries (the only form these calibration files use); no YAML library
    needed for it."""
    text = re.sub(r"#.*", "", path.read_text())
    return {m.group(1): _numbers(m.group(2)) for m in re.finditer(r"(\w+)\s*:\s*\[([^\]]*)\]", text, re.S)}


def load_omni_model(path: str, offset: tuple[float, float] = (0.0, 0.0)) -> OCamModel | MeiModel:
    """An OCamCalib ``calib_results.txt`` (or its YAML form: ss, invpol, xy, cde, shape) or a Mei
    YAML (K, D, Xi). ``offset`` is where the calibrated image's corner sits in the frame (the
    calibration was made on a crop). A bad file is one line naming it and the field."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise CalibrationError(f"{path}: cannot read: {e.strerror}") from None
    try:
        if p.suffix in (".yaml", ".yml"):
            d = _yaml_lists(p)
            if "Xi" in d:
                return _mei(d, offset)
            return _ocam(d["ss"], d["invpol"], d["xy"], d["cde"], d["shape"], offset)
        blocks = [_numbers(b) for b in re.split(r"#[^\n]*\n", text) if _numbers(b)]
        if offset == (0.0, 0.0) and len(blocks) > 6:  # "left right cropped pixel": the crop is the file's
            offset = (blocks[6][0], 0.0)
        return _ocam(blocks[0], blocks[1], blocks[2], blocks[3], blocks[4], offset)
    except KeyError as e:
        raise CalibrationError(f"{path}: {e.args[0]}: missing") from None
    except (IndexError, ValueError) as e:
        raise CalibrationError(f"{path}: not an OCamCalib or Mei calibration ({e})") from None


def _ocam(ss: list[float], invpol: list[float], xy: list[float], cde: list[float], shape: list[float],
          offset: tuple[float, float]) -> OCamModel:
    """The polynomials are written with their length first."""
    if int(ss[0]) != len(ss) - 1 or int(invpol[0]) != len(invpol) - 1:
        raise ValueError("ss/invpol: the first number must be the count of coefficients after it")
    if len(xy) != 2 or len(cde) != 3 or len(shape) != 2:
        raise ValueError("centre, affine c d e, or image size has the wrong count of numbers")
    return OCamModel(tuple(ss[1:]), tuple(invpol[1:]), xy[0], xy[1], cde[0], cde[1], cde[2], width=int(shape[1]),
                     height=int(shape[0]), offset=offset)


def _mei(d: dict[str, list[float]], offset: tuple[float, float]) -> MeiModel:
    k, dist, xi = d["K"], d["D"], d["Xi"]
    if len(k) != 9 or len(dist) != 4 or len(xi) != 1:
        raise ValueError("K needs 9 numbers, D 4 (k1 k2 p1 p2), Xi 1")
    rows = (tuple(k[0:3]), tuple(k[3:6]), tuple(k[6:9]))
    return MeiModel(rows, (dist[0], dist[1], dist[2], dist[3]), xi[0], offset)  # type: ignore[arg-type]
