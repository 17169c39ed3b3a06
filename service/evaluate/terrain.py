"""Scoring vegetation masks against labels, in the form of the paper's Table VIII and Figs. 13-14:
true-positive rate, false-positive rate, FP/TP, and the peak FP/TP over the images."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MaskRates:
    tp: int
    fp: int
    positives: int
    negatives: int

    @property
    def tpr(self) -> float:
        return self.tp / self.positives if self.positives else 0.0

    @property
    def fpr(self) -> float:
        return self.fp / self.negatives if self.negatives else 0.0

    @property
    def fp_per_tp(self) -> float:
        return self.fp / self.tp if self.tp else float("inf") if self.fp else 0.0


def mask_rates(predicted: np.ndarray, truth: np.ndarray, valid: np.ndarray | None = None) -> MaskRates:
    """Pixel counts of a predicted vegetation mask against the true one (within ``valid``)."""
    v = np.ones(truth.shape, bool) if valid is None else valid
    p, t = predicted & v, truth & v
    return MaskRates(int((p & t).sum()), int((p & ~t).sum()), int(t.sum()), int((~t & v).sum()))


def summary(rates: Sequence[MaskRates]) -> dict[str, float]:
    """Means over images (each image counts once, as the paper averages its datasets) and the peak FP/TP."""
    if not rates:
        return {"images": 0}
    ratios = [r.fp_per_tp for r in rates]
    return {"images": len(rates), "tpr": float(np.mean([r.tpr for r in rates])),
            "fpr": float(np.mean([r.fpr for r in rates])), "fp_per_tp": float(np.mean(ratios)),
            "peak_fp_per_tp": float(np.max(ratios))}
