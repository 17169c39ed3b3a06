"""Vegetation indices on registered images: NDVI (eq. 5) with a near-IR band, and the paper's
MNDVI (eq. 6) with far-IR in its place. Both bands are intensities on one scale (0-255)."""

from __future__ import annotations

import numpy as np


def normalized_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(a - b) / (a + b) per pixel, float32 in [-1, 1]; 0 where both are 0."""
    a32, b32 = a.astype(np.float32), b.astype(np.float32)
    total = a32 + b32
    out = np.zeros_like(total)
    np.divide(a32 - b32, total, out=out, where=total > 0)
    return out


def mndvi(ir: np.ndarray, red: np.ndarray) -> np.ndarray:
    """Eq. (6): MNDVI = (I_IR - I_RED) / (I_IR + I_RED), far-IR intensity against the red band."""
    return normalized_difference(ir, red)


def ndvi(nir: np.ndarray, red: np.ndarray) -> np.ndarray:
    """Eq. (5): the classical index, for a camera with a near-IR channel."""
    return normalized_difference(nir, red)


def ir_intensity(celsius: np.ndarray, low_c: float, high_c: float) -> np.ndarray:
    """Far-IR °C to the 0-255 intensity the indices and histograms work on (a fixed span, so a
    cooler scene reads darker, as the paper's IR images do); NaN (no reading) is 0."""
    scaled = (np.nan_to_num(celsius, nan=low_c) - low_c) * (255.0 / (high_c - low_c))
    return np.asarray(np.clip(scaled, 0, 255).astype(np.uint8))


def intensity_celsius(intensity: np.ndarray, low_c: float, high_c: float) -> np.ndarray:
    """The inverse of ir_intensity: an 8-bit IR image on that span back to °C."""
    return np.asarray(low_c + intensity.astype(np.float32) * np.float32((high_c - low_c) / 255.0))
