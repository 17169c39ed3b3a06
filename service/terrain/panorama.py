"""Unwrapping a mirror image into a rectangular panorama: a map made once, then one remap a frame.

Columns are bearing (0..360 deg about the mirror axis, column 0 and the last are neighbours),
rows run from the mirror's outer radius (top, highest in the world) to its inner radius. Every
panorama pixel's bearing and elevation come with the map, so what is found in the panorama (a
person, a patch of grass) has a direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from service.terrain.omni import OmniModel, ParabolicMirror, rays


@dataclass(frozen=True)
class Panorama:
    """A precomputed unwrapping: ``unwrap(image)`` is one cv2.remap on fixed-point maps."""

    map_xy: np.ndarray  # int16 [rows, cols, 2] (cv2.convertMaps' CV_16SC2)
    map_frac: np.ndarray  # uint16 [rows, cols] interpolation table index
    src_xy: np.ndarray  # float32 [rows, cols, 2]: the source pixel (col, row) of each panorama pixel
    bearing_rad: np.ndarray  # [cols]
    elevation_rad: np.ndarray  # [rows], up positive

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.src_xy.shape[0]), int(self.src_xy.shape[1])

    def unwrap(self, image: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        return np.asarray(cv2.remap(image, self.map_xy, self.map_frac, interpolation, borderMode=cv2.BORDER_CONSTANT))

    def bearing_of(self, col: np.ndarray | float) -> np.ndarray:
        """Bearing (rad, 0..2pi) at fractional panorama columns, wrapping across the seam."""
        cols = self.shape[1]
        return np.asarray(np.mod(np.asarray(col, float), cols) * (2 * np.pi / cols) + float(self.bearing_rad[0]))


def _panorama(src: np.ndarray, bearing: np.ndarray, elevation: np.ndarray) -> Panorama:
    src = src.astype(np.float32)
    xy, frac = cv2.convertMaps(src[..., 0], src[..., 1], cv2.CV_16SC2)
    return Panorama(xy, frac, src, bearing, elevation)


def bearings(cols: int, bearing0_deg: float = 0.0) -> np.ndarray:
    return np.asarray(np.deg2rad(bearing0_deg) + np.arange(cols) * (2 * np.pi / cols))


def circle_panorama(mirror: ParabolicMirror, rows: int, cols: int, bearing0_deg: float = 0.0) -> Panorama:
    """Rows evenly spaced in radius from the outer circle to the inner (a radial line of the
    mirror image is a column, a circle a row); elevation per row from eqs. (3)-(4)."""
    az = bearings(cols, bearing0_deg)
    r = np.linspace(mirror.outer_px, mirror.inner_px, rows)
    theta = az[None, :]
    cx, cy = mirror.centre
    src = np.stack(np.broadcast_arrays(cx + r[:, None] * np.sin(theta), cy + r[:, None] * np.cos(theta)), axis=-1)
    return _panorama(src, az, mirror.pitch(r) - np.pi / 2)


def radius_to_elevation(model: OmniModel, radii: np.ndarray) -> np.ndarray:
    """The model's elevation of the rays landing at these radii from its centre (numerically: the
    models' forward maps are what the files give)."""
    el = np.linspace(-np.deg2rad(85), np.deg2rad(85), 3401)
    az = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    px = model.project(rays(az[None, :], el[:, None]))
    r = np.hypot(px[..., 0] - model.centre[0], px[..., 1] - model.centre[1]).mean(axis=1)
    order = np.argsort(r)
    return np.asarray(np.interp(radii, r[order], el[order]))


def model_panorama(model: OmniModel, inner_px: float, outer_px: float, rows: int, cols: int,
                   bearing0_deg: float = 0.0) -> Panorama:
    """Rows evenly spaced in elevation between the rays of the outer and inner radii."""
    el_outer, el_inner = radius_to_elevation(model, np.array([outer_px, inner_px]))
    el = np.linspace(el_outer, el_inner, rows)
    az = bearings(cols, bearing0_deg)
    src = model.project(rays(az[None, :], el[:, None]))
    up = 1.0 if el_outer > el_inner else -1.0  # some models' z points down the world
    return _panorama(src, az, up * el)


def perspective_map(model: OmniModel, yaw_rad: float, pitch_rad: float, fov_rad: float, size: tuple[int, int]
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Maps for cv2.remap to a virtual pinhole view (size = (w, h)) looking at (yaw, pitch) in the
    model's frame: where straight lines of the world are straight again."""
    w, h = size
    f = (w / 2) / np.tan(fov_rad / 2)
    u, v = np.meshgrid(np.arange(w) - (w - 1) / 2, np.arange(h) - (h - 1) / 2)
    # camera frame: forward along the (yaw, pitch) ray, right and down across it
    fwd = rays(np.array(yaw_rad), np.array(pitch_rad))
    right = np.array([-np.sin(yaw_rad), np.cos(yaw_rad), 0.0])
    down = np.cross(fwd, right)
    d = fwd * f + u[..., None] * right + v[..., None] * down
    src = model.project(d / np.linalg.norm(d, axis=-1, keepdims=True)).astype(np.float32)
    return src[..., 0], src[..., 1]


def find_mirror(image: np.ndarray) -> tuple[tuple[float, float], float] | None:
    """The mirror's outer circle ((col, row) centre, radius) in an image, when the configuration
    does not give it: the strongest large circle (Hough). None when there is none."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    small = min(gray.shape)
    scale = 480.0 / small if small > 480 else 1.0  # Hough is cheap on a small copy
    g = cv2.GaussianBlur(cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA), (5, 5), 1.5)
    m = min(g.shape)
    found = cv2.HoughCircles(g, cv2.HOUGH_GRADIENT, dp=1.5, minDist=m, param1=120, param2=40,
                             minRadius=int(0.25 * m), maxRadius=int(0.55 * m))
    if found is None:
        return None
    x, y, r = found[0][0]
    return (float(x / scale), float(y / scale)), float(r / scale)
