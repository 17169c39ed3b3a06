"""People the laser sees where the camera's detector has no box (the camera-laser rig's laser_people),
and whether the laser sees someone standing."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.messages import Intrinsics, LaserScan
from service.detect.detectors.laser_legs import unboxed_legs
from service.detect.measurement.camera import CameraPose
from service.detect.measurement.measure import laser_in_image
from service.detect.measurement.still_legs import both_legs_still

K = Intrinsics(fx=420.0, fy=420.0, cx=319.5, cy=239.5)
SIZE = (640, 480)
CAMERA = CameraPose(height_m=1.0)
LASER = CameraPose(height_m=0.3)
ANGLES = np.radians(np.arange(-90.0, 90.0, 0.5))


def scan(legs: list[tuple[float, float]] = (), boards: list[tuple[float, float, float]] = ()) -> np.ndarray:
    """Ranges of a scan of a wall 5 m ahead, with legs (circles of 6 cm at (x, y)) and boards
    (x, y from, y to) in front of it."""
    d = np.stack([np.cos(ANGLES), np.sin(ANGLES)], axis=1)
    with np.errstate(divide="ignore"):
        ranges = np.where(d[:, 0] > 0.1, 5.0 / d[:, 0], 9.0).clip(max=9.0)
    for cx, cy in legs:  # nearest hit of each ray with the circle
        b = d @ np.array([cx, cy])
        disc = b * b - (cx * cx + cy * cy - 0.06**2)
        hit = (disc >= 0) & (b > 0)
        ranges = np.where(hit, np.minimum(ranges, b - np.sqrt(np.where(hit, disc, 0))), ranges)
    for x, y0, y1 in boards:
        t = x / np.maximum(d[:, 0], 1e-9)
        y = t * d[:, 1]
        ranges = np.where((d[:, 0] > 0.1) & (y >= y0) & (y <= y1), np.minimum(ranges, t), ranges)
    return ranges


def found(ranges: np.ndarray, boxes: np.ndarray | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    seen = laser_in_image(ranges, float(ANGLES[0]), float(ANGLES[1] - ANGLES[0]), LASER, CAMERA, K)
    return unboxed_legs(seen, np.zeros((0, 4)) if boxes is None else boxes, K, CAMERA, SIZE, max_range_m=6.0)


def test_legs_where_no_box_is_are_a_person_whose_box_the_camera_would_see() -> None:
    # someone 1.4 m ahead, a little to the left: so near that the image cuts their legs
    (person,) = found(scan(legs=[(1.4, 0.25), (1.45, 0.05)]))
    xy, box = person
    assert xy == pytest.approx([1.37, 0.15], abs=0.05)  # between the legs, at their front
    column = K.cx - K.fx * 0.15 / 1.4  # where the body's middle is in the image
    assert box[0] < column < box[0] + box[2]
    assert box[1] + box[3] == SIZE[1]  # cut by the image's bottom ...
    assert box[1] == pytest.approx(K.cy - K.fy * (1.72 - 1.0) / 1.37, abs=5)  # ... the head of someone 1.72 m tall
    assert box[2] == pytest.approx(K.fx * 0.5 / 1.37, rel=0.1)  # half a metre wide


def test_legs_in_a_box_are_that_box_s_person() -> None:
    legs = scan(legs=[(1.4, 0.25), (1.45, 0.05)])
    column = K.cx - K.fx * 0.15 / 1.4
    assert found(legs, np.array([[column - 40, 0.0, 80.0, 480.0]])) == []
    assert len(found(legs, np.array([[column + 150, 0.0, 80.0, 480.0]]))) == 1  # a box elsewhere: someone else


def test_things_that_are_not_legs_are_not_people() -> None:
    assert found(scan()) == []  # the wall
    assert found(scan(boards=[(2.0, -0.5, 0.5)])) == []  # a board a metre wide
    assert found(scan(legs=[(7.0, 0.2), (7.0, 0.0)])) == []  # legs beyond the range the laser is sure of


def test_the_background_between_someone_s_legs_is_not_a_person() -> None:
    (person,) = found(scan(legs=[(2.0, 0.3), (2.0, 0.0)]))  # the wall seen between legs 0.3 m apart
    assert person[0] == pytest.approx([1.95, 0.15], abs=0.05)


def test_someone_behind_a_person_found_so_is_theirs() -> None:
    # legs 1.4 m ahead, and another pair 3 m ahead in the same column (hidden by the first person)
    (near,) = found(scan(legs=[(1.4, 0.25), (1.45, 0.05), (3.0, 0.28), (3.0, 0.1)]))
    assert near[0][0] == pytest.approx(1.37, abs=0.05)


def _scan_message(ranges: np.ndarray, angle_min: float = float(ANGLES[0])) -> LaserScan:
    return LaserScan(angle_min_rad=angle_min, angle_increment_rad=float(ANGLES[1] - ANGLES[0]), range_min_m=0.05,
                     range_max_m=10.0, ranges_m=ranges.astype(np.float32))


def _beams_near(ranges: np.ndarray, legs: list[tuple[float, float]]) -> np.ndarray:
    """The beams falling on the legs (what laser_measure gives the pipeline as the person's)."""
    d = np.stack([np.cos(ANGLES), np.sin(ANGLES)], axis=1) * ranges[:, None]
    near = np.zeros(ranges.shape[0], bool)
    for x, y in legs:
        near |= np.hypot(d[:, 0] - x, d[:, 1] - y) < 0.1
    return np.flatnonzero(near)


def test_someone_is_standing_when_both_their_legs_hold_still_between_scans() -> None:
    rng = np.random.default_rng(0)
    apart = [(2.5, 0.1), (2.5, -0.1)]  # two legs side by side, 20 cm apart
    before = _scan_message(scan(apart) + rng.normal(0, 0.01, ANGLES.shape))  # the laser's noise: 1 cm
    now = _scan_message(scan(apart) + rng.normal(0, 0.01, ANGLES.shape))
    beams = _beams_near(np.asarray(now.ranges_m, float), apart)
    assert both_legs_still(beams, now, before)
    # one leg moved 10 cm (a step; at 10 Hz, a walker's swinging leg moves more): walking
    stepped = [(2.4, 0.1), (2.5, -0.1)]
    moved = _scan_message(scan(stepped))
    assert not both_legs_still(_beams_near(np.asarray(moved.ranges_m, float), stepped), moved, before)
    # one leg seen (the other hidden behind it): the leg a walker stands on is still too, so unknown
    behind = [(2.5, 0.0), (2.8, 0.0)]
    one = _scan_message(scan(behind))
    one_beams = _beams_near(np.asarray(one.ranges_m, float), behind[:1])
    assert one_beams.size >= 2 and not both_legs_still(one_beams, one, _scan_message(scan(behind)))
    # no scan before, or one of other beams: unknown
    assert not both_legs_still(beams, now, None)
    assert not both_legs_still(beams, now, _scan_message(np.asarray(before.ranges_m, float), angle_min=-1.0))
