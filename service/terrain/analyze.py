"""The terrain worker's work on one colour + thermal pair, no Zenoh: register the two (unwrap
each mirror camera into the same bearing x elevation panorama, or scale an ordinary thermal
image onto the colour one), segment (trf.py), and summarise as a Terrain message."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from schemas import Terrain
from service.config.workers import OmniCamera, TerrainWorker
from service.errors import CalibrationError
from service.terrain.omni import ParabolicMirror, load_omni_model
from service.terrain.panorama import Panorama, circle_panorama, find_mirror, model_panorama
from service.terrain.trf import Segmentation, TrfParams, segment
from service.terrain.vegetation import ir_intensity, ndvi

INNER_SHARE = 0.2  # without an inner radius: the camera's own reflection fills the middle fifth


def omni_panorama(cam: OmniCamera, image: np.ndarray, rows: int, cols: int, what: str) -> Panorama:
    """The unwrapping of one mirror camera, from its configuration and (for what it leaves out)
    its first image."""
    centre, outer = cam.centre_px, cam.outer_px
    if outer is None or (cam.model is None and centre is None):  # a calibrated model knows its own centre
        found = find_mirror(image)
        if found is None:
            raise CalibrationError(f"workers.terrain.{what}: no mirror circle found in the image; set centre_px and "
                                   "outer_px")
        centre, outer = centre or found[0], outer or found[1]
    inner = cam.inner_px or INNER_SHARE * outer
    if cam.model is not None:
        return model_panorama(load_omni_model(cam.model, cam.offset_px), inner, outer, rows, cols, cam.bearing0_deg)
    assert centre is not None
    mirror = ParabolicMirror(centre, inner, outer, cam.horizon_px or (inner + outer) / 2)
    return circle_panorama(mirror, rows, cols, cam.bearing0_deg)


@dataclass
class Registered:
    """A colour + thermal pair on the same pixels."""

    bgr: np.ndarray
    celsius: np.ndarray  # NaN where the thermal camera does not see
    valid: np.ndarray  # bool: both see it
    panorama: Panorama | None  # the colour camera's unwrapping, when omni (its bearings and elevations)
    nir: np.ndarray | None = None  # a near-IR band on the same pixels: classical NDVI (eq. 5) instead of MNDVI


class TerrainAnalyzer:
    def __init__(self, cfg: TerrainWorker) -> None:
        self.cfg = cfg
        self.params = TrfParams(index_threshold=cfg.index_threshold, method=cfg.method, spread_sigma=cfg.spread_sigma,
                                fusion=cfg.fusion, seed=cfg.seed)
        self.color_pano: Panorama | None = None
        self.thermal_pano: Panorama | None = None

    def register(self, bgr: np.ndarray, celsius: np.ndarray) -> Registered:
        c = self.cfg
        if c.color_omni is not None:
            if self.color_pano is None:
                self.color_pano = omni_panorama(c.color_omni, bgr, c.panorama_rows, c.panorama_cols, "color_omni")
            bgr = self.color_pano.unwrap(bgr)
        if c.thermal_omni is not None:
            if self.thermal_pano is None:
                view = ir_intensity(celsius, c.ir_low_c, c.ir_high_c)
                self.thermal_pano = omni_panorama(c.thermal_omni, view, c.panorama_rows, c.panorama_cols, "thermal_omni")
            celsius = cv2.remap(np.nan_to_num(celsius, nan=-273.0).astype(np.float32), self.thermal_pano.map_xy,
                                self.thermal_pano.map_frac, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                borderValue=-273.0)
        if celsius.shape != bgr.shape[:2]:  # an ordinary pair on the same view at two resolutions
            celsius = cv2.resize(celsius.astype(np.float32), (bgr.shape[1], bgr.shape[0]), interpolation=cv2.INTER_LINEAR)
        celsius = np.where(celsius < -200, np.nan, celsius).astype(np.float32)  # outside the mirror ring
        valid = np.isfinite(celsius) & (bgr.max(axis=2) > 0)
        return Registered(bgr, celsius, valid, self.color_pano)

    def segment(self, r: Registered) -> Segmentation:
        ir8 = ir_intensity(r.celsius, self.cfg.ir_low_c, self.cfg.ir_high_c)
        index = ndvi(r.nir, r.bgr[..., 2]) if r.nir is not None else None
        return segment(r.bgr[..., 2], ir8, self.params, r.valid, index)

    def terrain(self, r: Registered, s: Segmentation) -> Terrain:
        f = s.fractions(r.valid)
        ok, png = cv2.imencode(".png", s.trf.astype(np.uint8) * 255, [cv2.IMWRITE_PNG_COMPRESSION, 3])
        bearings, passable = sectors(s, r, self.cfg.sectors, self.cfg.obstacle_band_deg) if r.panorama else ([], [])
        return Terrain(vegetation_fraction=f["vegetation"], index_fraction=f["index"], warm_fraction=f["warm"],
                       cold_fraction=f["cold"], thresholds=list(s.thresholds), mask_png=png.tobytes() if ok else None,
                       panorama=r.panorama is not None, sector_bearing_deg=bearings, sector_passable=passable)


def sectors(s: Segmentation, r: Registered, n: int, band_deg: tuple[float, float]) -> tuple[list[float], list[float]]:
    """Per bearing sector, the share of what stands in the obstacle band (elevations at the robot's
    height) that is vegetation (it can be driven through) or the cold class (open sky)."""
    assert r.panorama is not None
    el = np.rad2deg(r.panorama.elevation_rad)
    rows = (el >= band_deg[0]) & (el <= band_deg[1])
    open_ = (s.trf | (s.classes == 0) & (s.vegetation_class != 0))[rows]
    valid = r.valid[rows]
    cols = open_.shape[1]
    edges = np.linspace(0, cols, n + 1).astype(int)
    share = [float(open_[:, a:b][valid[:, a:b]].mean()) if valid[:, a:b].any() else 1.0 for a, b in zip(edges, edges[1:])]
    centre = [float(np.rad2deg(r.panorama.bearing_of((a + b) / 2))) % 360 for a, b in zip(edges, edges[1:])]
    return centre, share
