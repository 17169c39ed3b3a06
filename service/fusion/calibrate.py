"""Thermal <-> RGB-D calibration from a two-circle target (thermal-rgbd-fusion-human-detection.txt, III).

The target: two black circles on white with a heat source at each centre. Per pair of frames:
circle centres by Hough in RGB (refined to the dark disc's centroid), hot-spot centroids in
thermal, the target's distance from the depth image. From the two point pairs: the slope
difference (rotation), the length ratio (magnification) and the corrections that overlap the
segment midpoints. Across pairs: means of rotation, magnification and horizontal correction, and
the vertical correction as v(d) = v_inf - c / d (least squares); the paper's equation (2) as
written is fitted beside it for comparison.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

import cv2
import numpy as np

from service.errors import CalibrationError
from service.fusion.calibration import FORMAT
from service.fusion.thermal_model import ThermalModel


@dataclass
class PairResult:
    name: str
    distance_m: float
    rotation_rad: float
    magnification: float
    h_px: float
    v_px: float
    seconds: float
    thermal_length_px: float = 0.0  # segment length in thermal: longer segments measure better


@dataclass
class Skipped:
    name: str
    why: str


@dataclass
class Fit:
    model: ThermalModel
    rows: list[PairResult]
    skipped: list[Skipped]
    residuals_px: dict[str, float] = field(default_factory=dict)
    paper_eq2_residuals_px: list[float] = field(default_factory=list)


def rgb_circle_centres(color: np.ndarray) -> np.ndarray:
    """Centres [N, 2] of dark circles on a light board (Hough, then the dark disc's centroid)."""
    gray = cv2.cvtColor(color, cv2.COLOR_BGR2GRAY) if color.ndim == 3 else color
    blur = cv2.GaussianBlur(gray, (5, 5), 1.2)
    circles = cv2.HoughCircles(blur, cv2.HOUGH_GRADIENT, dp=1.0, minDist=12, param1=120, param2=22,
                               minRadius=4, maxRadius=120)
    if circles is None:
        return np.zeros((0, 2))
    out = []
    yy, xx = np.mgrid[0 : gray.shape[0], 0 : gray.shape[1]]
    for x, y, r in circles[0]:
        x0, x1 = int(max(0, x - 1.6 * r)), int(min(gray.shape[1], x + 1.6 * r + 1))
        y0, y1 = int(max(0, y - 1.6 * r)), int(min(gray.shape[0], y + 1.6 * r + 1))
        patch = gray[y0:y1, x0:x1].astype(np.float32)
        if patch.size == 0:
            continue
        rr = np.hypot(xx[y0:y1, x0:x1] - x, yy[y0:y1, x0:x1] - y)
        inside, ring = patch[rr < 0.6 * r], patch[(rr > 1.2 * r) & (rr < 1.5 * r)]
        # the target's circles: dark inside, white board all around
        if inside.size == 0 or ring.size == 0 or inside.mean() > 90 or np.percentile(ring, 10) < 150:
            continue
        dark = patch < (float(inside.mean()) + float(np.median(ring))) / 2
        n, lab, stats, cents = cv2.connectedComponentsWithStats(dark.astype(np.uint8))
        if n < 2:
            continue
        # the dark component nearest the Hough centre
        d = np.hypot(cents[1:, 0] + x0 - x, cents[1:, 1] + y0 - y)
        k = 1 + int(np.argmin(d))
        if d[k - 1] > 0.5 * r:
            continue
        out.append((cents[k, 0] + x0, cents[k, 1] + y0))
    out_arr = np.asarray(out, float).reshape(-1, 2)
    # Hough may report one circle twice (concentric edges): merge centres closer than a few px
    merged: list[np.ndarray] = []
    for c in out_arr:
        if all(np.hypot(*(c - m)) > 4 for m in merged):
            merged.append(c)
    return np.asarray(merged).reshape(-1, 2)


def thermal_hot_spots(celsius: np.ndarray) -> np.ndarray:
    """Centroids [N, 2] (temperature-weighted) of the hot spots: far above the scene's temperature."""
    t = np.nan_to_num(celsius, nan=float(np.nanmedian(celsius)))
    base, top = float(np.median(t)), float(t.max())
    if top - base < 10:
        return np.zeros((0, 2))
    mask = (t > base + 0.5 * (top - base)).astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask)
    out = []
    for i in range(1, n):
        ys, xs = np.nonzero(lab == i)
        w = t[ys, xs] - base
        out.append((float((xs * w).sum() / w.sum()), float((ys * w).sum() / w.sum())))
    return np.asarray(out, float).reshape(-1, 2)


def target_distance(depth_m: np.ndarray, centres: np.ndarray) -> float:
    """Median depth on the board around and between the two circle centres."""
    a, b = centres
    r = max(4, int(0.25 * np.hypot(*(b - a))))
    vals = []
    for c in (a, b, (a + b) / 2):
        x, y = int(round(c[0])), int(round(c[1]))
        patch = depth_m[max(0, y - r) : y + r + 1, max(0, x - 2 * r) : x + 2 * r + 1]
        vals.append(patch[np.isfinite(patch)])
    v = np.concatenate(vals)
    if v.size < 10:
        return float("nan")
    return float(np.median(v))


def measure_pair(name: str, color: np.ndarray, depth_m: np.ndarray, thermal_c: np.ndarray,
                 thermal_size: tuple[int, int]) -> PairResult | Skipped:
    t0 = time.perf_counter()
    p = rgb_circle_centres(color)
    if p.shape[0] != 2:
        return Skipped(name, f"found {p.shape[0]} circle(s) in RGB, need 2")
    q = thermal_hot_spots(thermal_c)
    if q.shape[0] != 2:
        return Skipped(name, f"found {q.shape[0]} hot spot(s) in thermal, need 2")
    p, q = p[np.argsort(p[:, 0])], q[np.argsort(q[:, 0])]  # left to right in both images
    d = target_distance(depth_m, p)
    if not math.isfinite(d):
        return Skipped(name, "no depth on the target")
    vp, vq = p[1] - p[0], q[1] - q[0]
    rot = math.atan2(vp[1], vp[0]) - math.atan2(vq[1], vq[0])
    mag = float(np.hypot(*vp) / np.hypot(*vq))
    c_th = np.array(thermal_size, float) / 2
    cr, sr = math.cos(rot), math.sin(rot)
    a = mag * np.array([[cr, -sr], [sr, cr]])
    placed = a @ ((q[0] + q[1]) / 2 - c_th) + mag * c_th  # thermal midpoint after rotate + magnify
    h, v = (p[0] + p[1]) / 2 - placed
    return PairResult(name, d, rot, mag, float(h), float(v), time.perf_counter() - t0, float(np.hypot(*vq)))


def paper_equation_2(d_cm: np.ndarray, v_max: float, d_max_cm: float) -> np.ndarray:
    """The paper's equation (2) exactly as printed (it has a pole near d = 62 cm)."""
    d = np.asarray(d_cm, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        far = v_max - (d_max_cm - d) / 15.0
        near = v_max - (d_max_cm - d) / (15.0 - (100.0 - d) * 0.4)
    return np.where(d > 100, far, near)


def fit(rows: list[PairResult], skipped: list[Skipped], thermal_size: tuple[int, int], min_pairs: int = 4) -> Fit:
    if len(rows) < min_pairs:
        raise CalibrationError(f"only {len(rows)} usable pair(s) of {len(rows) + len(skipped)}; need {min_pairs} "
                               "at two or more distances (see the skipped pairs above)")
    d = np.array([r.distance_m for r in rows])
    if np.ptp(d) < 0.3:
        raise CalibrationError(f"all usable pairs are at {d.mean():.2f} m; take pairs at several distances")
    v = np.array([r.v_px for r in rows])
    # A centre is found to a fraction of a pixel whatever the distance, so a pair's angle and
    # ratio are as good as its segment is long: weight by squared thermal segment length.
    w = np.array([max(r.thermal_length_px, 1.0) for r in rows]) ** 2
    design = np.stack([np.ones_like(d), -1.0 / d], axis=1)
    sw = np.sqrt(w)
    (v_inf, c), *_ = np.linalg.lstsq(design * sw[:, None], v * sw, rcond=None)
    model = ThermalModel(rotation_rad=float(np.average([r.rotation_rad for r in rows], weights=w)),
                         magnification=float(np.average([r.magnification for r in rows], weights=w)),
                         h_px=float(np.average([r.h_px for r in rows], weights=w)), v_inf_px=float(v_inf), c_pxm=float(c),
                         thermal_width=thermal_size[0], thermal_height=thermal_size[1])
    res = v - (v_inf - c / d)
    eq2 = v - paper_equation_2(d * 100, float(v.max()), float(d.max() * 100))
    return Fit(model, rows, skipped,
               {"v_rms": float(np.sqrt(np.mean(res**2))), "v_max": float(np.abs(res).max()),
                "h_std": float(np.std([r.h_px for r in rows])), "rotation_std": float(np.std([r.rotation_rad for r in rows])),
                "magnification_std": float(np.std([r.magnification for r in rows]))},
               [float(x) for x in eq2])


def table(f: Fit) -> str:
    """Per distance, like the paper's Table 2, then the fits' residuals."""
    lines = ["distance m   magnification   slope diff rad   horizontal px   vertical px   v fit px   eq.(2) px   time s"]
    by_d: dict[float, list[int]] = {}
    for i, r in enumerate(f.rows):
        by_d.setdefault(round(r.distance_m, 1), []).append(i)
    m = f.model
    for dist in sorted(by_d, reverse=True):
        idx = by_d[dist]
        rs = [f.rows[i] for i in idx]
        fitv = float(np.mean([m.v(r.distance_m) for r in rs]))
        eq2 = float(np.mean([f.rows[i].v_px - f.paper_eq2_residuals_px[i] for i in idx]))
        lines.append(f"{dist:10.2f}   {np.mean([r.magnification for r in rs]):13.4f}"
                     f"   {np.mean([r.rotation_rad for r in rs]):14.4f}"
                     f"   {np.mean([r.h_px for r in rs]):13.2f}   {np.mean([r.v_px for r in rs]):11.2f}   {fitv:8.2f}"
                     f"   {eq2:9.2f}   {np.mean([r.seconds for r in rs]):6.3f}")
    lines.append(f"{'mean':>10}   {m.magnification:13.4f}   {m.rotation_rad:14.4f}   {m.h_px:13.2f}"
                 f"   v(d) = {m.v_inf_px:.2f} - {m.c_pxm:.2f} / d")
    rms_eq2 = float(np.sqrt(np.nanmean(np.square(f.paper_eq2_residuals_px))))
    lines.append(f"residuals: parallax fit rms {f.residuals_px['v_rms']:.3f} px (max {f.residuals_px['v_max']:.3f}); "
                 f"paper eq. (2) as written rms {rms_eq2:.2f} px")
    return "\n".join(lines)


def document(f: Fit, rig: str, sensors: dict[str, str]) -> dict[str, Any]:
    now = datetime.now(timezone.utc).replace(microsecond=0)
    version = now.strftime("%Y%m%dT%H%M%SZ") + f"-{abs(hash((f.model.h_px, f.model.v_inf_px))) % 65536:04x}"
    return {
        "format": FORMAT, "version": version, "rig": rig, "sensors": sensors, "created": now.isoformat(),
        "thermal": {**f.model.to_dict(), "thermal_width": f.model.thermal_width, "thermal_height": f.model.thermal_height,
                    "method": "two-circle target, parallax fit v(d) = v_inf - c/d", "residuals_px": f.residuals_px,
                    "paper_eq2_residuals_px": f.paper_eq2_residuals_px,
                    "rows": [r.__dict__ for r in f.rows], "skipped": [s.__dict__ for s in f.skipped]},
    }


def checkerboard(rgb_images: list[np.ndarray], thermal_images: list[np.ndarray], pattern: tuple[int, int],
                 square_m: float) -> dict[str, Any]:
    """The standard route, for rigs with a heated checkerboard: intrinsics of both cameras and the
    thermal-from-RGB extrinsics (OpenCV calibrateCamera + stereoCalibrate), for the same file."""
    obj = np.zeros((pattern[0] * pattern[1], 3), np.float32)
    obj[:, :2] = np.mgrid[0 : pattern[0], 0 : pattern[1]].T.reshape(-1, 2) * square_m
    objs, rgb_pts, th_pts = [], [], []
    for rgb, th in zip(rgb_images, thermal_images):
        g = cv2.cvtColor(rgb, cv2.COLOR_BGR2GRAY) if rgb.ndim == 3 else rgb
        t8 = cv2.normalize(th, np.empty_like(th), 0, 255, cv2.NORM_MINMAX).astype(np.uint8) if th.dtype != np.uint8 else th
        ok1, c1 = cv2.findChessboardCorners(g, pattern)
        # a heated board's warm squares are bright in thermal: try it inverted, then as it is
        ok2, c2 = cv2.findChessboardCorners(255 - t8, pattern)
        if not ok2:
            ok2, c2 = cv2.findChessboardCorners(t8, pattern)
        if ok1 and ok2:
            crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)
            c1 = cv2.cornerSubPix(g, c1, (5, 5), (-1, -1), crit)
            objs.append(obj)
            rgb_pts.append(c1)
            th_pts.append(c2)
    if len(objs) < 3:
        raise CalibrationError(f"checkerboard {pattern} found in both images of only {len(objs)} pair(s); need 3")
    size_rgb = rgb_images[0].shape[1::-1]
    size_th = thermal_images[0].shape[1::-1]
    e1, k1, d1, _, _ = cv2.calibrateCamera(objs, rgb_pts, size_rgb, None, None)
    e2, k2, d2, _, _ = cv2.calibrateCamera(objs, th_pts, size_th, None, None)
    e, k1, d1, k2, d2, r, t, _, _ = cv2.stereoCalibrate(objs, rgb_pts, th_pts, k1, d1, k2, d2, size_rgb,
                                                         flags=cv2.CALIB_FIX_INTRINSIC)
    return {"rgb_K": k1.tolist(), "rgb_dist": d1.ravel().tolist(), "thermal_K": k2.tolist(),
            "thermal_dist": d2.ravel().tolist(), "R": r.tolist(), "T_m": t.ravel().tolist(),
            "rms_px": {"rgb": float(e1), "thermal": float(e2), "stereo": float(e)}, "pairs": len(objs)}
