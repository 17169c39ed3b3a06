"""Warm, person-sized regions in the registered thermal image: a detector that needs no weights.

It works in the dark. A region is kept when its size in metres (from the depth at its pixels) is
that of a person; regions that hold two people at different depths are split at the depth gap.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from schemas.messages import Intrinsics
from service.detect.detectors.detections import Detections
from service.detect.measurement.boxes import quantiles, region_box, sample_median, spread
from service.detect.measurement.camera import CameraPose


@dataclass(frozen=True)
class ThermalDetectorConfig:
    above_ambient_c: float = 2.5  # warmer than the scene's median by this much
    max_c: float = 41.0  # hotter than skin: a radiator, a lamp
    min_height_m: float = 0.45
    max_height_m: float = 2.3
    min_width_m: float = 0.15
    max_width_m: float = 1.4
    max_aspect: float = 1.1  # width / height: people are taller than wide (or cut off)
    min_pixels: int = 80
    depth_gap_m: float = 0.45
    single_width_m: float = 0.8  # wider than this, a region may be two people side by side


FLOOR_CLEARANCE_M = 0.08  # warm pixels lower than this above the floor are the floor
SPLIT_MIN_HEIGHT_M = 0.8  # a piece cut off by depth is a person of its own when at least this tall
BODY_DEPTH_SPREAD_M = 0.5  # ... and when most of it is at one depth (a body, not the floor behind)


def _finite_median(v: np.ndarray) -> float:
    return sample_median(v)


def _solid_part(pix: np.ndarray, width: int, min_pixels: int) -> np.ndarray | None:
    """The largest blob of a region once thin rims and strands are opened away (flat indices)."""
    ys, xs = np.divmod(pix, width)
    y0, x0 = ys.min(), xs.min()
    mask = np.zeros((ys.max() - y0 + 1, xs.max() - x0 + 1), np.uint8)
    mask[ys - y0, xs - x0] = 1
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[best, cv2.CC_STAT_AREA] < min_pixels:
        return None
    by, bx = np.nonzero(lab == best)
    result: np.ndarray | None = (by + y0) * width + (bx + x0)
    return result


def _widest_run(flags: np.ndarray) -> tuple[int, int]:
    """(length, start) of the longest run of True in FLAGS (the first of the longest)."""
    best, run, start = (0, 0), 0, 0
    for b, on in enumerate(flags):
        if on:
            if run == 0:
                start = b
            run += 1
            if run > best[0]:
                best = (run, start)
        else:
            run = 0
    return best


def _someone_behind(small: np.ndarray, depth_m: np.ndarray, k: Intrinsics, min_pixels: int) -> np.ndarray | None:
    """The small side's solid body when it is someone far behind (tall, at one depth), else None."""
    if _height_m(small, depth_m, k) < SPLIT_MIN_HEIGHT_M:
        return None  # not even all of it is tall enough
    body = _solid_part(small, depth_m.shape[1], min_pixels)
    if body is None or _height_m(body, depth_m, k) < SPLIT_MIN_HEIGHT_M:
        return None
    bd = depth_m.ravel()[body]
    p10, p90 = quantiles(bd[np.isfinite(bd)], (0.1, 0.9))
    return None if p90 - p10 > BODY_DEPTH_SPREAD_M else body


def _height_m(pix: np.ndarray, depth_m: np.ndarray, k: Intrinsics) -> float:
    """Height in metres of a region (flat indices) at its median depth."""
    rows = pix // depth_m.shape[1]
    d = _finite_median(depth_m.ravel()[pix])
    return float((rows.max() - rows.min() + 1) * d / k.fy) if np.isfinite(d) else 0.0


class ThermalDetector:
    def __init__(self, config: ThermalDetectorConfig | None = None) -> None:
        self.cfg = config or ThermalDetectorConfig()
        self._kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))  # at half resolution

    def warm_c(self, thermal_c: np.ndarray) -> float:
        """The lowest reading that counts as a warm body in this frame: the scene's typical
        temperature (its median; a sparse sample is as good and 16 times cheaper) plus a margin."""
        sample = thermal_c[::4, ::4]
        sample = sample[np.isfinite(sample)]
        ambient = float(np.median(sample)) if sample.size else 20.0
        return ambient + self.cfg.above_ambient_c

    def warm_mask(self, thermal_c: np.ndarray, warm_c: float | None = None) -> np.ndarray:
        low = self.warm_c(thermal_c) if warm_c is None else warm_c
        mask = ((thermal_c > low) & (thermal_c < self.cfg.max_c)).astype(np.uint8)  # NaN is neither
        return cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._kernel)

    def detect(self, thermal_c: np.ndarray, depth_m: np.ndarray | None, k: Intrinsics,
               step: int = 2, pose: CameraPose | None = None,
               warm_c: float | None = None) -> tuple[Detections, np.ndarray, list[np.ndarray]]:
        """Boxes and scores in full-resolution pixels, the label image, and each kept region's
        pixels (flat indices into the full-resolution image).

        ``warm_c``: this frame's warm threshold when the caller has it already (``warm_c``).

        With the camera's ``pose``, warm pixels on the floor are left out: warmth smeared onto
        the floor around walkers' feet (the thermal frame is older than the depth) would join
        people who walk close into one region.

        ``step`` 2 works on every other pixel: registered thermal carries about half the RGB
        resolution anyway, and the search costs a quarter.
        """
        if step > 1:
            # contiguous copies once: every region below indexes them flat
            th = np.ascontiguousarray(thermal_c[::step, ::step])
            dp = np.ascontiguousarray(depth_m[::step, ::step]) if depth_m is not None else None
            ks = Intrinsics(fx=k.fx / step, fy=k.fy / step, cx=k.cx / step, cy=k.cy / step)
            det, labels, regions = self._detect(th, dp, ks, step * step, pose, warm_c)
            full_w = thermal_c.shape[1]
            regions = [(r // th.shape[1]) * step * full_w + (r % th.shape[1]) * step for r in regions]
            return Detections(det.boxes * step, det.scores), labels, regions
        return self._detect(thermal_c, depth_m, k, 1, pose, warm_c)

    def _detect(self, thermal_c: np.ndarray, depth_m: np.ndarray | None, k: Intrinsics, area_scale: int,
                pose: CameraPose | None = None,
                warm_c: float | None = None) -> tuple[Detections, np.ndarray, list[np.ndarray]]:
        cfg = self.cfg
        min_pixels = max(4, cfg.min_pixels // area_scale)
        mask = self.warm_mask(thermal_c, warm_c)
        if pose is not None and depth_m is not None:
            rows = (np.arange(depth_m.shape[0], dtype=np.float32) - np.float32(k.cy)) / np.float32(k.fy)
            with np.errstate(invalid="ignore"):
                mask[depth_m * pose.height_slope(rows)[:, None] > pose.height_m - FLOOR_CLEARANCE_M] = 0
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        boxes, scores, regions = [], [], []
        wid = labels.shape[1]
        for i in range(1, n):
            if stats[i, cv2.CC_STAT_AREA] < min_pixels:
                continue
            bx, by, bw, bh = stats[i, :4]
            sy, sx = np.nonzero(labels[by : by + bh, bx : bx + bw] == i)
            pix = (sy + by) * wid + (sx + bx)
            parts = [q for p in self._split_by_depth(pix, depth_m, k, min_pixels)
                     for q in self._split_side_by_side(p, labels.shape[1], depth_m, k, min_pixels)]
            for part in parts:
                ys, xs = np.divmod(part, labels.shape[1])
                if part.size < min_pixels:
                    continue
                x0, x1, y0, y1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
                d = _finite_median(depth_m.ravel()[part]) if depth_m is not None else float("nan")
                if np.isfinite(d):
                    hm, wm = (y1 - y0) * d / k.fy, (x1 - x0) * d / k.fx
                    touches = y0 <= 1 or y1 >= labels.shape[0] - 1  # cut off by the frame: height unknown
                    if not (cfg.min_width_m <= wm <= cfg.max_width_m):
                        continue
                    if not touches and not (cfg.min_height_m <= hm <= cfg.max_height_m):
                        continue
                if (x1 - x0) > cfg.max_aspect * (y1 - y0) and y0 > 1 and y1 < labels.shape[0] - 1:
                    continue
                fill = part.size / float((x1 - x0) * (y1 - y0))
                boxes.append((x0, y0, x1 - x0, y1 - y0))
                scores.append(float(np.clip(0.45 + 0.8 * fill, 0.3, 0.95)))
                regions.append(part)
        if not boxes:
            return Detections.empty(), labels, []
        return Detections(np.asarray(boxes, float), np.asarray(scores)), labels, regions

    def person_sized(self, pix: np.ndarray, depth_m: np.ndarray, k: Intrinsics) -> bool:
        """Whether a region (flat indices, full resolution) is at least as big as a person's
        visible part: the detector's minimum width and height at its median depth."""
        if pix.size == 0:
            return False
        d = _finite_median(depth_m.ravel()[pix])
        if not np.isfinite(d):
            return False
        _, _, w, h = region_box(pix, depth_m.shape[1])
        return bool(w * d / k.fx >= self.cfg.min_width_m and h * d / k.fy >= self.cfg.min_height_m)

    def _split_side_by_side(self, pix: np.ndarray, width: int, depth_m: np.ndarray | None, k: Intrinsics,
                            min_pixels: int, depth_left: int = 2) -> list[np.ndarray]:
        """Two people side by side at one depth make one wide region with two heads: cut at the
        emptiest column between them, in the region's upper part (heads and shoulders)."""
        if depth_m is None or depth_left <= 0 or pix.size < 2 * min_pixels:
            return [pix]
        ys, xs = np.divmod(pix, width)
        d = _finite_median(depth_m.ravel()[pix])
        if not np.isfinite(d):
            return [pix]
        y0, y1 = int(ys.min()), int(ys.max()) + 1
        upper = ys < y0 + 0.4 * (y1 - y0)
        # the width that matters is of heads and shoulders: a striding walker's legs are wide
        x0, x1 = int(xs[upper].min()), int(xs[upper].max()) + 1
        if (x1 - x0) * d / k.fx <= self.cfg.single_width_m:
            return [pix]
        prof = np.bincount(np.clip(xs[upper] - x0, 0, None), minlength=x1 - x0).astype(float)
        prof = np.convolve(prof, np.ones(5) / 5, mode="same")
        lo, hi = int(0.2 * prof.size), int(0.8 * prof.size)
        if hi - lo < 3:
            return [pix]
        cut = lo + int(np.argmin(prof[lo:hi]))
        left_peak, right_peak = prof[:cut].max(initial=0), prof[cut:].max(initial=0)
        if prof[cut] > 0.35 * min(left_peak, right_peak):
            return [pix]
        left, right = pix[xs < x0 + cut], pix[xs >= x0 + cut]
        return [q for part in (left, right)
                for q in self._split_side_by_side(part, width, depth_m, k, min_pixels, depth_left - 1)]

    def _split_by_depth(self, pix: np.ndarray, depth_m: np.ndarray | None, k: Intrinsics,
                        min_pixels: int, depth_left: int = 3) -> list[np.ndarray]:
        """A warm region holding people at different depths is cut at the biggest depth gap, and
        each side again (three people, one behind the other, make three parts)."""
        if depth_m is None or depth_left <= 0:
            return [pix]
        d = depth_m.ravel()[pix]
        ok = np.isfinite(d)
        if ok.sum() < 2 * min_pixels:
            return [pix]
        v = d[ok]
        lo, hi = (float(q) for q in quantiles(spread(v, 1000), (0.02, 0.98)))
        if hi - lo < self.cfg.depth_gap_m:
            return [pix]
        # Depth histogram in 10 cm bins: two people are two modes with (almost) nothing between;
        # a few mixed pixels at their boundary must not bridge the gap.
        edges = np.arange(lo, hi + 0.1, 0.1)
        idx = np.floor((v - lo) / 0.1).astype(np.intp)
        hist = np.bincount(idx[(idx >= 0) & (idx < edges.size - 1)], minlength=edges.size - 1)
        width, first = _widest_run(hist <= max(2, 0.01 * v.size))
        if width * 0.1 < self.cfg.depth_gap_m - 0.15:  # a valley of about 30 cm
            return [pix]
        cut = float(edges[first] + width * 0.05)
        near = pix[ok & (d <= cut)]
        far = pix[ok & (d > cut)]
        if min(near.size, far.size) >= 0.2 * v.size:
            return [q for p in (near, far) for q in self._split_by_depth(p, depth_m, k, min_pixels, depth_left - 1)]
        # One side is small: a swinging arm, the rim of the other person (warm pixels on the
        # background where a walker was when the thermal frame was taken), or someone far behind,
        # small in the image. Only the last is a solid blob, tall, and at one depth.
        small, big = (near, far) if near.size < far.size else (far, near)
        body = _someone_behind(small, depth_m, k, min_pixels)
        if body is None:
            return [pix]
        return [q for p in (big, body) for q in self._split_by_depth(p, depth_m, k, min_pixels, depth_left - 1)]
