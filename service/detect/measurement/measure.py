"""A person's measurements from one fused frame: their pixels, distance, position, temperature.

Plain functions on numpy arrays. The person's own pixels are those of the box whose depth is
close to the person's depth (not the background inside the box) and that stand above the floor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from schemas.messages import Intrinsics
from service.detect.measurement.boxes import region_box, sample_median, spread
from service.detect.measurement.camera import CameraPose

TORSO_BAND_M = (0.95, 1.40)  # height above the floor where the torso is, for most adults
TRUNK_HALF_WIDTH_M = 0.12
DEPTH_TOLERANCE_M = 0.35
# Adults' torso front (half-depth ~0.11-0.13 m) is ahead of their shins' front (radius ~0.05 m)
# by about this much: what a knee-height laser sees is that much behind the body's front.
TORSO_AHEAD_OF_LEGS_M = 0.07
# A whole person's box says roughly how far they are: people are 1.5-1.95 m tall (the middle
# 1.72 m, so the range it gives is within about 13 % either way).
PERSON_HEIGHT_M = 1.72
HEIGHT_RANGE_RATIO = 1.35  # a laser cluster further off the box's range than this is someone else
LASER_GAP_M = 0.3  # laser points further apart in range than this are different things
# A knee-height laser sees legs, which swing a stride about the body as a person walks: a place
# from them is known to about this. Camera-laser rig, speed RMS (chosen on seeds 3, 11; held out
# 20, 21, 30): 0.59 m/s with depth's noise model, 0.49 with 0.15, 0.38 with 0.35, 0.35 with 0.5.
LASER_SIGMA_M = 0.35
# ... along the range, that is: the bearing comes from the box's middle column, which the arms move
# by a few centimetres (seeds 3, 11: speed RMS 0.35 -> 0.34 m/s placed on that bearing, 0.29 with
# the bearing trusted to 0.08 m; 0.04: the same)
LASER_ACROSS_SIGMA_M = 0.08
TEMPERATURE_PERCENTILE = 98.0
BOX_SAMPLES = 3000  # pixels sampled from a box: their medians place a person to well under a centimetre


@dataclass
class Measurement:
    box: np.ndarray  # xywh pixels
    score: float
    sources: list[str]
    distance_m: float | None = None
    position_m: np.ndarray | None = None  # base frame, the surface point through the body centre
    temperature_c: float | None = None
    temperature_pixels: int = 0
    pixels: int = 0
    radar_velocity_mps: float | None = None
    # the sensors say the person stands (a radar target of the echo's still part; both legs still
    # from one laser scan to the next): their velocity is zero, to this (m/s)
    standing_sigma_mps: float | None = None
    degraded: list[str] = field(default_factory=list)
    position_sigma_m: float | None = None  # None: depth's noise model
    # when the noise is not the same every way: position_sigma_m along this unit ground vector
    # (a laser's range to swinging legs), across_sigma_m across it (the bearing of the box)
    position_axis: np.ndarray | None = None
    across_sigma_m: float | None = None
    # a radar target's place as the speed filter takes it: its noise along the line of sight from
    # the radar and across it (m), finer than the tracking filter's position_sigma_m
    radar_sigma_m: tuple[float, float] | None = None
    # the number of the reading the position comes from, when readings come slower than frames (a
    # laser scans at a third of the camera's rate): a track's filter takes each reading once, and
    # on the frames after it only the new bearing (position_axis) when there is one
    position_reading: int | None = None
    laser_beams: np.ndarray | None = None  # the indices, in the scan, of the laser points on the person
    across_velocity: VelocityReading | None = None  # the speed across the line of sight, from the image's flow

    @property
    def ground_xy(self) -> np.ndarray | None:
        return None if self.position_m is None else self.position_m[:2]


@dataclass(frozen=True)
class VelocityReading:
    """One component of a person's ground velocity: along ``axis`` (a unit vector), m/s, to ``sigma_mps``."""

    axis: np.ndarray
    mps: float
    sigma_mps: float


def _roi(box: np.ndarray, width: int, height: int, pad_x: float, pad_y: float) -> tuple[int, int, int, int]:
    x, y, w, h = box
    x0 = int(max(0, np.floor(x - pad_x)))
    y0 = int(max(0, np.floor(y - pad_y)))
    x1 = int(min(width, np.ceil(x + w + pad_x)))
    y1 = int(min(height, np.ceil(y + h + pad_y)))
    return x0, y0, max(x1, x0 + 1), max(y1, y0 + 1)


def measure(box: np.ndarray, score: float, sources: list[str], depth_m: np.ndarray, thermal_c: np.ndarray | None,
            k: Intrinsics, pose: CameraPose, region: np.ndarray | None = None, refine: bool = True,
            region_only: bool = False, warm_c: float | None = None) -> Measurement:
    """Measure one detection.

    Parameters
    ----------
    box: detection [x, y, w, h] in RGB pixels.
    depth_m: depth in metres (NaN = none), RGB geometry.
    thermal_c: registered thermal °C (NaN outside), or None.
    region: flat pixel indices of the warm region that produced the box (thermal detections),
        used for the person's depth and temperature.
    refine: replace the box by the extent of the person's own pixels in this frame (thermal
        detections may come from a thermal frame captured up to one thermal period earlier).
    region_only: the region is exactly the person's pixels (a region already cut from someone
        touching them): measure it alone, without looking for more of the person around it.
    warm_c: the lowest reading that is a warm body in this frame (the thermal detector's rule): a
        person whose warmest pixels are cooler is not seen by the thermal camera (behind glass,
        covered up), and has no temperature rather than the glass's.
    """
    m = Measurement(box=np.asarray(box, float), score=score, sources=list(sources))
    if region_only and region is not None and region.size >= 10:
        own = _region_pixels(m, region, depth_m, k, pose)
    else:
        own = _box_pixels(m, region, depth_m, k, pose, refine)
    if own is None:
        m.degraded.append("depth")
    else:
        d, xo, yo, base_z, flat = own
        if d.size:
            p = _body_centre(d, xo, yo, base_z)
            m.distance_m = float(np.linalg.norm(p))
            m.position_m = pose.to_base(p[None])[0]
        if region is None:
            region = flat  # temperature from the person's own pixels
    if thermal_c is not None and region is not None and region.size:
        t = thermal_c.ravel()[region]
        t = t[np.isfinite(t)]
        if t.size:
            # the 98th percentile by one partial sort (np.percentile sorts and interpolates)
            kth = min(t.size - 1, int(TEMPERATURE_PERCENTILE / 100.0 * (t.size - 1) + 0.5))
            warmest = float(np.partition(t, kth)[kth])
            if warm_c is None or warmest > warm_c:
                m.temperature_c = warmest
                m.temperature_pixels = int(t.size)
    if thermal_c is None:
        m.degraded.append("thermal")
    return m


Pixels = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # d, x, y (optical), height, flat index


def _box_pixels(m: Measurement, region: np.ndarray | None, depth_m: np.ndarray, k: Intrinsics, pose: CameraPose,
                refine: bool) -> Pixels | None:
    """The person's own pixels in (and, with refine, around) the box: near the person's depth and
    above the floor. Sets m.box (refined) and m.pixels."""
    hgt, wid = depth_m.shape
    d0 = _person_depth(m.box, depth_m, region)
    if d0 is None:
        return None
    # Let the box grow by what a walker covers in one thermal period (about 0.25 m).
    pad = 0.25 * k.fx / d0 if refine else 0.0
    x0, y0, x1, y1 = _roi(m.box, wid, hgt, pad, 0.05 * m.box[3] if refine else 0.0)
    # A few thousand pixels measure a person as well as all of them: sample the box that finely.
    st = max(1, int(np.ceil(np.sqrt((x1 - x0) * (y1 - y0) / BOX_SAMPLES))))
    d = depth_m[y0:y1:st, x0:x1:st]
    rows = (np.arange(y0, y1, st, dtype=np.float32) - np.float32(k.cy)) / np.float32(k.fy)
    cols = (np.arange(x0, x1, st, dtype=np.float32) - np.float32(k.cx)) / np.float32(k.fx)
    # height above the floor is h - d * slope(row): the floor test is one bound on d per row
    slope = pose.height_slope(rows)
    with np.errstate(invalid="ignore"):
        own = (np.abs(d - np.float32(d0)) < DEPTH_TOLERANCE_M) & (d * slope[:, None] < pose.height_m - 0.08)
    if refine and own.any():
        n, lab, stats, _ = cv2.connectedComponentsWithStats(own.astype(np.uint8), connectivity=8)
        if n > 1:
            # the component nearest the detection's centre is the person
            cx, cy = (m.box[0] + m.box[2] / 2 - x0) / st, (m.box[1] + m.box[3] / 2 - y0) / st
            areas = stats[1:, cv2.CC_STAT_AREA].astype(float)
            centres = np.stack([stats[1:, 0] + stats[1:, 2] / 2, stats[1:, 1] + stats[1:, 3] / 2], axis=1)
            dist = np.hypot(centres[:, 0] - cx, centres[:, 1] - cy) * st / max(m.box[3], 1.0)
            best = 1 + int(np.argmax(areas / (1.0 + 4.0 * dist)))
            own = lab == best
            s = stats[best]
            m.box = np.array([x0 + s[0] * st, y0 + s[1] * st, s[2] * st, s[3] * st], float)
    iy, ix = np.nonzero(own)
    m.pixels = int(iy.size) * st * st
    dd = d[iy, ix]
    return dd, cols[ix] * dd, rows[iy] * dd, pose.height_m - dd * slope[iy], (iy * st + y0) * wid + (ix * st + x0)


def _region_pixels(m: Measurement, region: np.ndarray, depth_m: np.ndarray, k: Intrinsics,
                   pose: CameraPose) -> Pixels | None:
    """The region's pixels with depth, above the floor; the box becomes the region's extent."""
    wid = depth_m.shape[1]
    r = spread(region, BOX_SAMPLES)
    d = depth_m.ravel()[r]
    ok = np.isfinite(d)
    if ok.sum() < 10:
        return None
    r, d = r[ok], d[ok]
    v, u = np.divmod(r, wid)
    rows = (v.astype(np.float32) - np.float32(k.cy)) / np.float32(k.fy)
    base_z = pose.height_m - d * pose.height_slope(rows)
    keep = base_z > 0.08
    d, u, rows, base_z = d[keep], u[keep], rows[keep], base_z[keep]
    m.box = region_box(region, wid)
    m.pixels = int(region.size)
    cols = (u.astype(np.float32) - np.float32(k.cx)) / np.float32(k.fx)
    return d, cols * d, rows * d, base_z, region


def _body_centre(d: np.ndarray, xo: np.ndarray, yo: np.ndarray, base_z: np.ndarray) -> np.ndarray:
    """The surface point through the body's axis (optical frame), from the person's own pixels
    (all with depth, so their medians need no NaN filtering)."""
    torso = (base_z >= TORSO_BAND_M[0]) & (base_z <= TORSO_BAND_M[1])
    use = torso
    if np.count_nonzero(torso) >= 10:
        # the trunk only: swinging arms beside it would make the position sway with the gait
        trunk = torso & (np.abs(xo - _median(xo[torso])) < TRUNK_HALF_WIDTH_M)
        if np.count_nonzero(trunk) >= 10:
            use = trunk
    else:
        use = np.ones(xo.shape, bool)
    return np.array([_median(xo[use]), _median(yo[use]), _median(d[use])])


def _median(v: np.ndarray) -> float:
    """The upper median of finite values, by one partial sort (as sample_median, minus its checks)."""
    if v.size > 2048:
        return sample_median(v)
    mid = v.size // 2
    return float(np.partition(v, mid)[mid])


def _person_depth(box: np.ndarray, depth_m: np.ndarray, region: np.ndarray | None) -> float | None:
    """The person's depth: median over their warm region, else the near mode of the box's core."""
    if region is not None and region.size >= 10:
        d = sample_median(depth_m.ravel()[spread(region, 2048)])
        if np.isfinite(d):
            return d
    hgt, wid = depth_m.shape
    x, y, w, h = box
    x0, x1 = int(max(0, x + 0.3 * w)), int(min(wid, x + 0.7 * w))
    y0, y1 = int(max(0, y + 0.15 * h)), int(min(hgt, y + 0.6 * h))
    if x1 <= x0 or y1 <= y0:
        return None
    st = max(1, int(np.ceil(np.sqrt((x1 - x0) * (y1 - y0) / 1000.0))))  # a first guess: a thousand pixels do
    core = depth_m[y0:y1:st, x0:x1:st].ravel()
    core = core[np.isfinite(core)]
    if core.size < 10:
        return None
    # The person is in front of what is behind them: take the nearer part, then its median.
    k40 = int(0.4 * (core.size - 1))
    near = core[core <= np.partition(core, k40)[k40] + DEPTH_TOLERANCE_M]
    return sample_median(near)


@dataclass(frozen=True)
class LaserInImage:
    """A scan's points in front of the camera: in the base frame, and the image column each falls in."""

    base: np.ndarray  # [N, 3]
    u: np.ndarray  # [N]
    beam: np.ndarray  # [N] each point's index in the scan


def laser_in_image(ranges_m: np.ndarray, angle_min: float, angle_step: float, laser: CameraPose, pose: CameraPose,
                   k: Intrinsics) -> LaserInImage:
    """The scan through the camera model, once a frame for every box (``laser``: the laser's pose
    on the robot, its height, offsets and yaw; pitch unused)."""
    base = laser_points(ranges_m, angle_min, angle_step, laser)
    beam = np.flatnonzero(valid_ranges(ranges_m))
    opt = pose.to_optical(base) if base.shape[0] else np.zeros((0, 3))
    front = opt[:, 2] > 0.1
    opt, base = opt[front], base[front]
    return LaserInImage(base, k.fx * opt[:, 0] / opt[:, 2] + k.cx, beam[front])


def laser_measure(m: Measurement, scan: LaserInImage, k: Intrinsics, pose: CameraPose, image_h: int | None = None,
                  strict: bool = False) -> bool:
    """Distance and position from the laser points that project into the box, when depth has none
    (camera-laser-fusion-amr-fleet.txt: laser points through the camera model into the image).

    The points in the box are split into things by range; the person is the nearest thing, unless
    the box is of a whole person (``image_h`` given and the box not cut by the image's edge),
    whose height says how far they are: then the thing at about that range (the legs of someone
    nearer, across the box's columns, are not theirs). ``strict`` (a box the detector is unsure
    of): a box cut by the image's edge needs its nearest thing no further than its visible height
    allows, as a whole box needs one at its height's range. Returns whether the laser gave a
    measurement.
    """
    base, u = scan.base, scan.u
    x, _, w, _ = m.box
    # the middle of the box first: at its sides are the legs of whoever stands beside or in front
    inside = (u >= x + 0.2 * w) & (u <= x + 0.8 * w)
    if inside.sum() < 2:
        inside = (u >= x) & (u <= x + w)
    if inside.sum() < 2:
        return False
    pts = base[inside]
    ground = np.hypot(pts[:, 0] - pose.x_m, pts[:, 1] - pose.y_m)
    near = _person_points(ground, m.box, k, image_h, strict)
    if near is None:
        return False
    p_base = np.median(pts[near], axis=0)
    m.laser_beams = scan.beam[inside][near]
    # the record's distance is to the body's front at the camera's height, not down to the knees:
    # the range on the ground from the camera to the legs, less how far the torso stands out
    ground = ground[near]
    m.distance_m = float(np.median(ground)) - TORSO_AHEAD_OF_LEGS_M
    # the place: at the legs' range, on the bearing of the box's middle column (the whole body's,
    # which the legs' swing does not move)
    axis = box_bearing(m.box, k, pose)
    if axis is not None and float(axis @ (p_base[:2] - pose.origin[:2])) > 0:
        p_base = np.array([*(pose.origin[:2] + axis * float(np.median(ground))), p_base[2]])
        m.position_axis, m.across_sigma_m = axis, LASER_ACROSS_SIGMA_M
    m.position_m = p_base
    m.position_sigma_m = LASER_SIGMA_M
    if "depth" in m.degraded:
        m.degraded.remove("depth")
    return True


# A place from the image alone (the laser missed them) is known to this share of its range along
# the line of sight (a foot row a few pixels off, a person of another height), to at least
# GROUND_SIGMA_MIN_M
GROUND_SIGMA_RATIO = 0.3
GROUND_SIGMA_MIN_M = 0.5


def ground_measure(m: Measurement, k: Intrinsics, pose: CameraPose, image_h: int) -> bool:
    """Distance and position from the image alone, for a box no sensor ranged: the ray through
    the middle of its bottom row meets the floor where the person stands (the box not cut by
    the image's bottom edge), else the ray through its top row meets a head's height
    (PERSON_HEIGHT_M; the top not cut, the camera below it). Placed on the box's bearing, trusted
    to GROUND_SIGMA_RATIO of the range along it. Returns whether it placed them."""
    x, y, w, h = m.box
    r = pose.rotation()
    if y + h < image_h - 2:
        ray, height = r @ np.array([(x + w / 2 - k.cx) / k.fx, (y + h - k.cy) / k.fy, 1.0]), 0.0
    elif y > 2:
        ray, height = r @ np.array([(x + w / 2 - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0]), PERSON_HEIGHT_M
    else:
        return False
    rise = height - pose.origin[2]
    if ray[2] * rise <= 1e-9:  # the ray never reaches that height in front of the camera
        return False
    foot = pose.origin + ray * (rise / ray[2])
    ground = float(np.hypot(*(foot[:2] - pose.origin[:2])))
    axis = box_bearing(m.box, k, pose)
    if axis is None or not 0.3 < ground < 30.0:
        return False
    m.distance_m = ground
    m.position_m = np.array([*(pose.origin[:2] + axis * ground), pose.origin[2]])
    m.position_axis, m.across_sigma_m = axis, LASER_ACROSS_SIGMA_M
    m.position_sigma_m = max(GROUND_SIGMA_MIN_M, GROUND_SIGMA_RATIO * ground)
    return True


def box_bearing(box: np.ndarray, k: Intrinsics, pose: CameraPose) -> np.ndarray | None:
    """The unit ground vector (base frame) from the camera through the box's middle column."""
    x, y, w, h = box
    ray = pose.rotation() @ np.array([(x + w / 2 - k.cx) / k.fx, (y + h / 2 - k.cy) / k.fy, 1.0])
    n = float(np.hypot(ray[0], ray[1]))
    return ray[:2] / n if n > 1e-6 else None


def valid_ranges(ranges_m: np.ndarray) -> np.ndarray:
    """Which of a scan's ranges are readings (not a miss, not the laser's own window)."""
    result: np.ndarray = np.isfinite(ranges_m) & (ranges_m > 0.05)
    return result


def laser_points(ranges_m: np.ndarray, angle_min: float, angle_step: float, laser: CameraPose) -> np.ndarray:
    """[N, 3] the scan's valid points in the base frame, at the laser's height."""
    ang = angle_min + angle_step * np.arange(ranges_m.shape[0])
    ok = valid_ranges(ranges_m)
    r, a = ranges_m[ok].astype(float), ang[ok] + laser.yaw_rad
    return np.stack([laser.x_m + r * np.cos(a), laser.y_m + r * np.sin(a), np.full_like(r, laser.height_m)], axis=1)


def _person_points(ground: np.ndarray, box: np.ndarray, k: Intrinsics, image_h: int | None,
                   strict: bool = False) -> np.ndarray | None:
    """Which of the laser points in a box (their ranges on the ground) are the person's: one
    thing (a run of ranges with no gap over LASER_GAP_M), the nearest or the one at the range
    the box's height says; None when no thing fits."""
    order = np.argsort(ground)
    r = ground[order]
    starts = np.flatnonzero(np.r_[True, np.diff(r) > LASER_GAP_M])
    ends = np.r_[starts[1:], r.shape[0]]
    things = [(s, e) for s, e in zip(starts, ends) if e - s >= 2] or [(s, e) for s, e in zip(starts, ends)]
    _, y, _, h = box
    whole = image_h is not None and y > 2 and y + h < image_h - 2 and h > 0
    if whole:
        expected = k.fy * PERSON_HEIGHT_M / h
        ratio = np.array([max(float(np.median(r[s:e])) / expected, expected / float(np.median(r[s:e])))
                          for s, e in things])
        if ratio.min() > HEIGHT_RANGE_RATIO:
            return None  # nothing in the box at the person's range: the laser does not see them
        s, e = things[int(np.argmin(ratio))]
    else:
        s, e = things[0]  # cut by the image's edge (near): the person's legs are the nearest thing
        # ... and a person seen this tall is at most this far (more of them is out of the image)
        if strict and h > 0 and float(np.median(r[s:e])) > k.fy * PERSON_HEIGHT_M / h * HEIGHT_RANGE_RATIO:
            return None
    near = np.zeros(ground.shape[0], bool)
    near[order[s:e]] = True
    return near
