"""Thresholded region fusion (TRF, Table VI): the MNDVI vegetation mask cut to the thermal region
whose temperature is vegetation's, so red-absorbing paint and warm man-made surfaces that fool the
index alone drop out.

Step 1 the index mask; step 2 the IR image split into materials of like temperature (eq. 11);
step 3 the vegetation region grown from the index's pixels in the thermal class most of them fall
in, over the temperatures within ``spread_sigma`` of theirs; step 4 the fusion: the index AND
that region (``fusion = "vegetation"``, Fig. 8 row 1), or the index minus the grown
non-vegetation region (``"nonvegetation"``, Fig. 8 row 2: fewer false detects, more misses).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from service.terrain.thermal_regions import (
    genetic_thresholds,
    grow,
    histogram,
    otsu_threshold,
    three_class_thresholds,
    triangle_threshold,
)
from service.terrain.vegetation import mndvi

ThresholdMethod = Literal["otsu", "triangle", "multi", "genetic"]
Fusion = Literal["vegetation", "nonvegetation"]


@dataclass(frozen=True)
class TrfParams:
    index_threshold: float = 0.3
    method: ThresholdMethod = "multi"
    spread_sigma: float = 2.5
    fusion: Fusion = "vegetation"
    nonvegetation_margin_px: int = 2
    seed: int = 0
    genetic_budget_s: float = 0.05


@dataclass
class Segmentation:
    index: np.ndarray  # float32 MNDVI (or NDVI)
    index_mask: np.ndarray  # bool: the index alone
    classes: np.ndarray  # uint8: thermal class per pixel, 0 the coldest
    thresholds: tuple[int, ...]
    vegetation_class: int
    thermal_vegetation: np.ndarray  # bool: the grown vegetation region
    trf: np.ndarray  # bool: the fused result

    def fractions(self, valid: np.ndarray | None = None) -> dict[str, float]:
        """Share of the (valid) pixels that are vegetation (TRF), index-only vegetation, and of each
        thermal class by name: coldest (sky), vegetation's, warmest (sun-warmed solid ground)."""
        v = np.ones(self.trf.shape, bool) if valid is None else valid
        n = max(int(v.sum()), 1)
        out = {"vegetation": float((self.trf & v).sum() / n), "index": float((self.index_mask & v).sum() / n)}
        top = len(self.thresholds)
        out["cold"] = float(((self.classes == 0) & v).sum() / n) if self.vegetation_class != 0 else 0.0
        out["warm"] = float(((self.classes == top) & v).sum() / n) if self.vegetation_class != top else 0.0
        return out


def thresholds(ir8: np.ndarray, valid: np.ndarray, p: TrfParams) -> tuple[int, ...]:
    """Step 2: the IR image's material thresholds, by the configured method."""
    hist = histogram(ir8, valid)
    if p.method == "otsu":
        return (otsu_threshold(hist),)
    if p.method == "triangle":
        return (triangle_threshold(ir8, valid),)
    if p.method == "genetic":
        return genetic_thresholds(hist, seed=p.seed, budget_s=p.genetic_budget_s)
    return three_class_thresholds(hist)


def segment(red: np.ndarray, ir8: np.ndarray, p: TrfParams, valid: np.ndarray | None = None,
            index: np.ndarray | None = None) -> Segmentation:
    """Steps 1-4 on a registered red band and far-IR intensity image (uint8, same shape).
    ``index`` replaces MNDVI (NDVI from a near-IR band); ``valid`` masks pixels outside either view."""
    v = np.ones(red.shape, bool) if valid is None else valid
    idx = mndvi(ir8, red) if index is None else index
    index_mask = (idx > p.index_threshold) & v
    ts = thresholds(ir8, v, p)
    classes = np.digitize(ir8, np.asarray(ts)).astype(np.uint8)
    # the thermal class holding the largest share of the index's pixels is vegetation's temperature
    counts = np.bincount(classes[index_mask], minlength=len(ts) + 1)
    sizes = np.maximum(np.bincount(classes[v], minlength=len(ts) + 1), 1)
    veg = int(np.argmax(counts / sizes)) if index_mask.any() else -1
    seeds = index_mask & (classes == veg)
    if seeds.any():
        vals = ir8[seeds].astype(np.float32)
        mu, sd = float(vals.mean()), float(vals.std()) + 1.0
        region = grow(ir8, seeds, mu - p.spread_sigma * sd, mu + p.spread_sigma * sd) & v
    else:
        region = np.zeros(red.shape, bool)
    if p.fusion == "vegetation":
        fused = index_mask & region
    else:
        other = (~region & v).astype(np.uint8)
        k = 2 * p.nonvegetation_margin_px + 1
        if p.nonvegetation_margin_px > 0:
            other = cv2.dilate(other, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
        fused = index_mask & (other == 0)
    return Segmentation(idx, index_mask, classes, ts, veg, region, fused)
