"""Thermal regions of a far-IR image (section III-C): histogram thresholds that split it into
materials of like temperature, and region growing from seeds.

Eq. (11), sigma_within(T) = n_B(T) sigma_B^2(T) + n_F(T) sigma_F^2(T), is the within-class
variance of a split at T (n_B, n_F the class shares from the CDF of eqs. (9)-(10)): minimised it
is Otsu's threshold; with two thresholds it splits three materials (sky, vegetation, pavement by
day). The exhaustive search over both thresholds is exact and cheap on a 256-bin histogram; the
paper's genetic algorithm searches the same objective (``genetic_thresholds``), seeded and bounded.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

LEVELS = 256


def histogram(image: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Eq. (9): P(i) = n_i / n over the 256 grey levels of a uint8 image (within ``mask``)."""
    values = image[mask] if mask is not None else image.ravel()
    counts = np.bincount(values.ravel(), minlength=LEVELS).astype(np.float64)
    return np.asarray(counts / max(counts.sum(), 1.0))


def _moments(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cumulative sums with a leading 0: share, first and second moment below each level."""
    i = np.arange(LEVELS, dtype=np.float64)
    z = np.zeros(1)
    return np.concatenate([z, np.cumsum(p)]), np.concatenate([z, np.cumsum(p * i)]), np.concatenate([z, np.cumsum(p * i * i)])


def _class_spread(w: np.ndarray, m1: np.ndarray, m2: np.ndarray) -> np.ndarray:
    """n * sigma^2 of a class from its share and moments: m2 - m1^2 / n (0 for an empty class)."""
    out = np.zeros_like(w)
    np.divide(m1 * m1, w, out=out, where=w > 1e-12)
    return np.asarray(m2 - out)


def within_class_variance(p: np.ndarray) -> np.ndarray:
    """Eq. (11) for every split T = 1..255 (index T-1): background levels < T, foreground >= T."""
    c0, c1, c2 = _moments(p)
    t = np.arange(1, LEVELS)
    back = _class_spread(c0[t], c1[t], c2[t])
    fore = _class_spread(c0[-1] - c0[t], c1[-1] - c1[t], c2[-1] - c2[t])
    return np.asarray(back + fore)


def otsu_threshold(p: np.ndarray) -> int:
    """The T minimising eq. (11)."""
    return int(np.argmin(within_class_variance(p))) + 1


def triangle_threshold(image: np.ndarray, mask: np.ndarray | None = None) -> int:
    """The triangle method (OpenCV's) on the image's histogram."""
    values = image[mask] if mask is not None else image.ravel()
    t, _ = cv2.threshold(values.reshape(-1, 1), 0, 255, cv2.THRESH_BINARY | cv2.THRESH_TRIANGLE)
    return int(t) + 1  # OpenCV's t is the last level of the lower class


def three_class_objective(p: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """Eq. (11) with two thresholds: the within-class variance of levels < t1, t1..t2-1, >= t2."""
    c0, c1, c2 = _moments(p)
    t1, t2 = np.asarray(t1), np.asarray(t2)
    low = _class_spread(c0[t1], c1[t1], c2[t1])
    mid = _class_spread(c0[t2] - c0[t1], c1[t2] - c1[t1], c2[t2] - c2[t1])
    high = _class_spread(c0[-1] - c0[t2], c1[-1] - c1[t2], c2[-1] - c2[t2])
    return np.asarray(low + mid + high)


def three_class_thresholds(p: np.ndarray) -> tuple[int, int]:
    """Both thresholds by exhaustive search (every 1 <= t1 < t2 <= 255 at once)."""
    t1, t2 = np.triu_indices(LEVELS - 1, k=1)
    t1, t2 = t1 + 1, t2 + 1
    best = int(np.argmin(three_class_objective(p, t1, t2)))
    return int(t1[best]), int(t2[best])


def genetic_thresholds(p: np.ndarray, seed: int = 0, population: int = 40, generations: int = 60,
                       budget_s: float = 0.05) -> tuple[int, int]:
    """The paper's genetic search of the two region thresholds on the eq. (11) objective:
    tournament selection, blend crossover, Gaussian mutation, the best kept. Seeded, and it
    stops after ``generations`` or ``budget_s``, whichever comes first."""
    rng = np.random.default_rng(seed)
    pop = np.sort(rng.integers(1, LEVELS, (population, 2)), axis=1)

    def fitness(q: np.ndarray) -> np.ndarray:
        q = np.sort(np.clip(q, 1, LEVELS - 1), axis=1)
        f = three_class_objective(p, q[:, 0], q[:, 1])
        return np.where(q[:, 0] < q[:, 1], f, np.inf)

    score = fitness(pop)
    deadline = time.perf_counter() + budget_s
    for _ in range(generations):
        if time.perf_counter() > deadline:
            break
        a, b = rng.integers(0, population, (2, population))
        parents = np.where((score[a] < score[b])[:, None], pop[a], pop[b])
        mates = parents[rng.permutation(population)]
        mix = rng.random((population, 1))
        children = np.rint(mix * parents + (1 - mix) * mates + rng.normal(0, 6, (population, 2))).astype(int)
        children = np.sort(np.clip(children, 1, LEVELS - 1), axis=1)
        child_score = fitness(children)
        children[0], child_score[0] = pop[np.argmin(score)], score.min()  # elitism
        pop, score = children, child_score
    best = pop[int(np.argmin(score))]
    return int(best[0]), int(best[1])


def grow(image: np.ndarray, seeds: np.ndarray, low: float, high: float) -> np.ndarray:
    """Region growing: the 8-connected parts of the band low <= value <= high that hold a seed."""
    band = ((image >= low) & (image <= high)).astype(np.uint8)
    n, labels = cv2.connectedComponents(band, connectivity=8)
    keep = np.zeros(n, bool)
    keep[np.unique(labels[seeds & (band > 0)])] = True
    keep[0] = False
    return np.asarray(keep[labels])
