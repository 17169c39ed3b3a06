"""The torso's flow across the image (service/detect/measurement/image_motion.py) on synthetic frames."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from service.detect.measurement.image_motion import _row_medians, torso_shift

BOX = np.array([[260.0, 100.0, 80.0, 240.0]])  # a person's box, xywh


def _frames(shift_px: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A static textured room, and a textured person in BOX moved ``shift_px`` to the right."""
    rng = np.random.default_rng(seed)
    room = cv2.GaussianBlur(rng.integers(0, 255, (480, 640), dtype=np.uint8), (5, 5), 1.5)
    person = cv2.GaussianBlur(rng.integers(0, 255, (480, 640), dtype=np.uint8), (7, 7), 2.0)
    mask = np.zeros((480, 640), np.uint8)
    x, y, w, h = BOX[0].astype(int)
    mask[y:y + h, x:x + w] = 1

    def frame(dx: float) -> np.ndarray:
        move = np.float32([[1, 0, dx], [0, 1, 0]])
        p = cv2.warpAffine(person, move, (640, 480), flags=cv2.INTER_LINEAR)
        m = cv2.warpAffine(mask, move, (640, 480), flags=cv2.INTER_NEAREST)
        return np.where(m > 0, p, room).astype(np.uint8)

    return frame(0.0), frame(shift_px)


@pytest.mark.parametrize("shift", [-3.4, 0.0, 0.6, 2.3, 7.5])
def test_a_torso_s_shift_is_found_to_a_fraction_of_a_pixel(shift: float) -> None:
    before, now = _frames(shift)
    box = BOX + [shift, 0, 0, 0]  # this frame's box, on the person where they are now
    found, spread = torso_shift(before, now, box)
    assert found[0] == pytest.approx(shift, abs=0.1)
    assert spread[0] < 0.2


def test_a_box_off_its_person_reads_the_room_s_stillness_with_a_wide_spread() -> None:
    """A box drawn half on the person, half on the room: the points disagree, and say so."""
    before, now = _frames(4.0)
    box = BOX + [4.0 + 0.5 * BOX[0, 2], 0, 0, 0]  # its torso columns straddle the person's edge
    _, spread = torso_shift(before, now, box)
    _, on_person = torso_shift(before, now, BOX + [4.0, 0, 0, 0])
    assert spread[0] > 0.2 and spread[0] > 20 * on_person[0]


def test_a_box_on_a_blank_wall_or_out_of_the_image_has_no_reading() -> None:
    blank = np.full((480, 640), 128, np.uint8)
    found, spread = torso_shift(blank, blank, BOX)
    assert np.isnan(found[0]) and np.isnan(spread[0])
    before, now = _frames(1.0)
    found, _ = torso_shift(before, now, np.array([[700.0, 100.0, 80.0, 240.0]]))
    assert np.isnan(found[0])
    found, _ = torso_shift(before, now, np.zeros((0, 4)))
    assert found.shape == (0,)


@settings(max_examples=300, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 8), st.integers(1, 12)),
              elements=st.one_of(st.just(np.nan), st.floats(-50, 50))))
def test_each_box_s_median_is_numpy_s_median_of_its_points_followed(rows: np.ndarray) -> None:
    """The medians of all boxes in one sort are each box's own median, over the points not lost."""
    counted = np.isfinite(rows).sum(axis=1)
    expected = [np.median(r[np.isfinite(r)]) if np.isfinite(r).any() else np.nan for r in rows]
    assert np.array_equal(_row_medians(rows, counted), np.array(expected, float).reshape(-1), equal_nan=True)
