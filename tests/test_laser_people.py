"""People the laser sees where the camera's detector has no box (the camera-laser rig's laser_people)."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.messages import Intrinsics
from service.detect.attributes import laser_in_image
from service.detect.camera import CameraPose
from service.detect.laser_people import unboxed_legs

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
