"""CFAR detectors on power maps (linear power, not dB)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy import ndimage


def ca_cfar_1d(profile: np.ndarray, guard: int, train: int, threshold_db: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell-averaging CFAR along a 1D power profile.

    Returns the detection mask and the noise estimate per cell. Edge cells use the training
    cells that exist (one-sided at the ends).
    """
    n = profile.shape[0]
    c = np.concatenate([[0.0], np.cumsum(profile, dtype=np.float64)])
    idx = np.arange(n)
    lo_a, lo_b = np.clip(idx - guard - train, 0, n), np.clip(idx - guard, 0, n)
    hi_a, hi_b = np.clip(idx + guard + 1, 0, n), np.clip(idx + guard + train + 1, 0, n)
    total = (c[lo_b] - c[lo_a]) + (c[hi_b] - c[hi_a])
    count = (lo_b - lo_a) + (hi_b - hi_a)
    noise = total / np.maximum(count, 1)
    alpha = 10 ** (threshold_db / 10)
    return profile > alpha * noise, noise


def _ring_mean(power: np.ndarray, guard: int, train: int) -> np.ndarray:
    """Mean over the training ring around each cell (Doppler wraps, range reflects)."""
    outer = 2 * (guard + train) + 1
    inner = 2 * guard + 1
    mode: list[Literal["wrap", "reflect"]] = ["wrap", "reflect"]  # axis 0 Doppler, axis 1 range
    big = ndimage.uniform_filter(power, size=outer, mode=mode) * outer**2
    small = ndimage.uniform_filter(power, size=inner, mode=mode) * inner**2
    result: np.ndarray = (big - small) / (outer**2 - inner**2)
    return result


def ca_cfar_2d(power: np.ndarray, guard: int, train: int, threshold_db: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell-averaging CFAR on a [doppler, range] map."""
    noise = _ring_mean(power, guard, train)
    return power > (10 ** (threshold_db / 10)) * noise, noise


def os_cfar_2d(power: np.ndarray, guard: int, train: int, threshold_db: float,
               rank: float = 0.75) -> tuple[np.ndarray, np.ndarray]:
    """Ordered-statistic CFAR: the noise is the ``rank`` quantile of the training ring."""
    outer = 2 * (guard + train) + 1
    fp = np.ones((outer, outer), bool)
    g0 = train
    fp[g0 : g0 + 2 * guard + 1, g0 : g0 + 2 * guard + 1] = False
    k = int(rank * (fp.sum() - 1))
    h = guard + train
    # Doppler wraps, range reflects: pad by hand (rank filters take one mode for all axes)
    padded = np.pad(np.pad(power, ((h, h), (0, 0)), mode="wrap"), ((0, 0), (h, h)), mode="reflect")
    noise = ndimage.rank_filter(padded, rank=k, footprint=fp, mode="nearest")[h:-h, h:-h]
    return power > (10 ** (threshold_db / 10)) * noise, noise
