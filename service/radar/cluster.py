"""DBSCAN on the few tens of cells a radar frame yields, exactly, in plain numpy."""

from __future__ import annotations

import numpy as np


def dbscan(points: np.ndarray, eps: float, min_samples: int) -> np.ndarray:
    """Cluster labels per point (-1 = noise), as DBSCAN with the Euclidean metric.

    Core points (at least ``min_samples`` neighbours within ``eps``, themselves included) that
    are within ``eps`` of each other form clusters; border points join a neighbouring core's.
    A radar frame has tens of cells, so this builds the full neighbour matrix in one numpy call
    and walks it in plain Python: no index to build, no library overhead.
    """
    n = points.shape[0]
    if n == 0:
        return np.zeros(0, np.int64)
    diff = points[:, None, :] - points[None, :, :]
    near = (np.einsum("ijk,ijk->ij", diff, diff) <= eps * eps).tolist()
    neighbours = [[j for j, ok in enumerate(row) if ok] for row in near]
    core = [len(nb) >= min_samples for nb in neighbours]
    labels = [-1] * n
    current = 0
    for start in range(n):
        if not core[start] or labels[start] >= 0:
            continue
        labels[start] = current
        stack = [start]
        while stack:
            i = stack.pop()
            for j in neighbours[i]:
                if labels[j] < 0:
                    labels[j] = current
                    if core[j]:  # border points join but do not extend the cluster
                        stack.append(j)
        current += 1
    return np.asarray(labels, np.int64)
