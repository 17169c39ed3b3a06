"""Box helpers on [N, 4] arrays of [x, y, w, h] pixels. Degenerate input never gives NaN."""

from __future__ import annotations

import numpy as np


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box in a [N, 4] against every box in b [M, 4] (xywh). Zero-area boxes give 0."""
    a = np.asarray(a, float).reshape(-1, 4)
    b = np.asarray(b, float).reshape(-1, 4)
    aw, ah = np.maximum(a[:, 2:3], 0), np.maximum(a[:, 3:4], 0)
    bw, bh = np.maximum(b[:, 2], 0), np.maximum(b[:, 3], 0)
    iw = np.minimum(a[:, 0:1] + aw, b[:, 0] + bw) - np.maximum(a[:, 0:1], b[:, 0])
    ih = np.minimum(a[:, 1:2] + ah, b[:, 1] + bh) - np.maximum(a[:, 1:2], b[:, 1])
    inter = np.maximum(iw, 0) * np.maximum(ih, 0)
    union = aw * ah + bw * bh - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(union > 0, inter / union, 0.0)  # NaN union compares False: 0
    return out if np.isfinite(out).all() else np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)


def region_box(pix: np.ndarray, width: int) -> np.ndarray:
    """The [x, y, w, h] extent of a region given as flat pixel indices of an image ``width`` wide."""
    ys, xs = np.divmod(pix, width)
    return np.array([xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1], float)


def covered(box: np.ndarray, by: np.ndarray) -> float:
    """The fraction of ``box``'s area (xywh) that box ``by`` covers."""
    x, y, w, h = (float(v) for v in box)
    bx, bY, bw, bh = (float(v) for v in by)
    ix = max(0.0, min(x + w, bx + bw) - max(x, bx))
    iy = max(0.0, min(y + h, bY + bh) - max(y, bY))
    return ix * iy / max(w * h, 1e-9)


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression, best score first (OpenCV's, in C++)."""
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    scores = np.asarray(scores, float).reshape(-1)
    ok = np.isfinite(boxes).all(axis=1) & np.isfinite(scores)
    if ok.all() and boxes.shape[0] and scores.min() >= 0:
        import cv2

        kept = cv2.dnn.NMSBoxes(boxes.tolist(), scores.tolist(), score_threshold=0.0, nms_threshold=float(iou))
        keep = np.asarray(kept, np.int64).reshape(-1)
        result: np.ndarray = keep[np.argsort(-scores[keep], kind="stable")]
        return result
    return _nms_numpy(boxes, scores, iou)


def _nms_numpy(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    order = np.argsort(-scores, kind="stable")
    keep: list[int] = []
    while order.size:
        i = int(order[0])
        keep.append(i)
        if order.size == 1:
            break
        rest = order[1:]
        ov = iou_matrix(boxes[i : i + 1], boxes[rest])[0]
        order = rest[ov <= iou]
    return np.asarray(keep, dtype=np.int64)


def clip_boxes(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    b = np.asarray(boxes, float).reshape(-1, 4)
    xyxy = np.concatenate([b[:, :2], b[:, :2] + b[:, 2:]], axis=1)
    np.clip(xyxy, 0, (width, height, width, height), out=xyxy)
    xyxy[:, 2:] -= xyxy[:, :2]
    return xyxy


def sample_median(v: np.ndarray, cap: int = 2048) -> float:
    """Median of the finite values, from an even subsample of at most ``cap`` of them.

    A person covers tens of thousands of pixels; two thousand give the same median to well
    under a centimetre, ten times faster. NaN when nothing is finite.
    """
    v = np.asarray(v).ravel()
    if v.size > cap:
        v = v[:: v.size // cap]
    v = v[np.isfinite(v)]
    if not v.size:
        return float("nan")
    mid = v.size // 2
    return float(np.partition(v, mid)[mid])  # the upper median: one partial sort, no interpolation


def quantiles(v: np.ndarray, qs: tuple[float, ...]) -> np.ndarray:
    """Nearest-rank quantiles (0..1) of a non-empty array by one partial sort: np.percentile
    sorts and interpolates, several times slower on the few thousand pixels of a region."""
    v = np.asarray(v).ravel()
    ks = [min(v.size - 1, max(0, int(round(q * (v.size - 1))))) for q in qs]
    return np.partition(v, ks)[ks]


_GOLDEN = 0.6180339887498949


def spread(a: np.ndarray, m: int) -> np.ndarray:
    """At most ``m`` elements of ``a``, spread over all of it. A region's pixels are row-major
    flat indices, so every n-th of them can fall in the same few columns; a golden-ratio
    sequence of positions does not line up with any row width."""
    if a.size <= m:
        return a
    idx = (np.arange(m) * _GOLDEN % 1.0 * a.size).astype(np.intp)
    idx.sort()
    return a[idx]
