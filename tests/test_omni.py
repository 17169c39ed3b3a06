"""Omnidirectional unwrapping: synthetic mirror images whose geometry is known, and the real
calibrated images in ../shared/data/omni_catadioptric."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from service.errors import CalibrationError
from service.terrain.omni import OCamModel, ParabolicMirror, load_omni_model
from service.terrain.panorama import circle_panorama, find_mirror, model_panorama, perspective_map
from tests.conftest import MODEL, SHARED

OMNI = SHARED / "data" / "omni_catadioptric"
INDOOR = OMNI / "indoor_2022-07-22"
# the outdoor calibrations were made on crops of the 1920x1080 frame: where each crop's corner is,
# found from the mirror's centre (the camera's dark reflection at (911, 588) in the frame)
OUTDOOR_OFFSETS = {"scara.yaml": (302.0, 98.0), "mei.yaml": (294.0, 69.0)}
needs_data = pytest.mark.skipif(not INDOOR.exists(), reason="../shared/data/omni_catadioptric is not there")


def test_radial_lines_become_columns_and_circles_rows() -> None:
    centre, inner, outer = (331.0, 237.0), 50.0, 225.0
    img = np.zeros((480, 640), np.uint8)
    bearings = np.deg2rad(np.arange(0, 360, 30) + 7.0)
    for b in bearings:  # eq. (2): theta = atan2(x, y)
        end = (centre[0] + 300 * np.sin(b), centre[1] + 300 * np.cos(b))
        cv2.line(img, (round(centre[0] * 16), round(centre[1] * 16)), (round(end[0] * 16), round(end[1] * 16)), 255, 1,
                 cv2.LINE_AA, shift=4)
    radii = (80.0, 130.0, 190.0)
    rings = np.zeros_like(img)
    for r in radii:
        cv2.circle(rings, (round(centre[0] * 16), round(centre[1] * 16)), round(r * 16), 255, 1, cv2.LINE_AA, shift=4)
    mirror = ParabolicMirror(centre, inner, outer, h_px=150.0)
    pano = circle_panorama(mirror, rows=176, cols=1440)

    lines = pano.unwrap(img).astype(float)
    cols_per_rad = 1440 / (2 * np.pi)
    for b in bearings:
        expect = b * cols_per_rad
        lo, hi = int(expect) - 6, int(expect) + 7
        band = lines[20:-20, lo:hi]
        found = lo + (band * np.arange(band.shape[1])).sum(1) / band.sum(1)  # per row, the line's column
        assert np.abs(found - expect).max() < 1.0, (np.rad2deg(b), np.abs(found - expect).max())

    circles = pano.unwrap(rings).astype(float)
    rows_per_px = (176 - 1) / (outer - inner)
    for r in radii:
        expect = (outer - r) * rows_per_px
        lo, hi = int(expect) - 5, int(expect) + 6
        band = circles[lo:hi, :]
        found = lo + (band * np.arange(band.shape[0])[:, None]).sum(0) / band.sum(0)  # per column, the ring's row
        assert np.abs(found - expect).max() < 1.0, (r, np.abs(found - expect).max())
    # eqs. (3)-(4): the horizon circle (r = h) is elevation 0, rows above it look up
    assert abs(np.interp(150.0, np.linspace(outer, inner, 176)[::-1], pano.elevation_rad[::-1])) < 1e-6
    assert pano.elevation_rad[0] > 0 > pano.elevation_rad[-1]


def test_unwrap_is_a_map_made_once_a_640x480_frame_to_the_papers_181x1760() -> None:
    pano = circle_panorama(ParabolicMirror((320.0, 240.0), 40.0, 230.0, 160.0), 181, 1760)
    frame = np.random.default_rng(1).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    out = pano.unwrap(frame)
    assert out.shape == (181, 1760, 3)
    # the fixed-point map samples where the float map says (to its 1/32 px)
    exact = cv2.remap(frame, pano.src_xy[..., 0], pano.src_xy[..., 1], cv2.INTER_LINEAR)
    assert np.abs(out.astype(int) - exact).mean() < 1.0
    assert pano.bearing_of(1760.5) == pytest.approx(pano.bearing_of(0.5))  # across the seam


def test_find_mirror_on_a_synthetic_image() -> None:
    img = np.full((480, 640, 3), 20, np.uint8)
    cv2.circle(img, (300, 250), 200, (180, 170, 160), -1)
    cv2.circle(img, (300, 250), 45, (30, 30, 30), -1)
    found = find_mirror(img)
    assert found is not None
    (x, y), r = found
    assert abs(x - 300) < 4 and abs(y - 250) < 4 and abs(r - 200) < 6


def corner_line_residual(corners: np.ndarray) -> float:
    """RMS distance (px) of a board's corners from the straight line fitted to each row and column."""
    out = []
    for line in list(corners) + list(corners.transpose(1, 0, 2)):
        d = line - line.mean(0)
        normal = np.linalg.svd(d)[2][1]
        out.append(d @ normal)
    return float(np.sqrt(np.mean(np.concatenate(out) ** 2)))


@needs_data
def test_real_calibrated_image_unwraps_with_the_checkerboard_straight() -> None:
    model = load_omni_model(str(INDOOR / "calib_results.txt"))
    assert isinstance(model, OCamModel) and model.offset == (300.0, 0.0)  # the file's own crop
    image = cv2.imread(str(INDOOR / "example.jpg"))
    found = find_mirror(image)
    assert found is not None and np.hypot(found[0][0] - model.centre[0], found[0][1] - model.centre[1]) < 15

    pano = model_panorama(model, 235, 600, 300, 1760)
    assert pano.elevation_rad[0] > 0 > pano.elevation_rad[-1]
    # a pinhole view towards the board (bearing of panorama column 300, a little below the horizon)
    mx, my = perspective_map(model, float(pano.bearing_rad[300]), np.deg2rad(-8), np.deg2rad(60), (800, 800))
    view = cv2.cvtColor(cv2.remap(image, mx, my, cv2.INTER_LINEAR), cv2.COLOR_BGR2GRAY)
    ok, corners = cv2.findChessboardCorners(view, (6, 9))
    assert ok, "the checkerboard is not found in the unwrapped view"
    corners = cv2.cornerSubPix(view, corners, (5, 5), (-1, -1), (3, 50, 0.01)).reshape(9, 6, 2)
    square = float(np.linalg.norm(np.diff(corners, axis=1), axis=-1).mean())
    straight = corner_line_residual(corners) / square
    # the same corners where they are in the mirror image: curved
    pts = corners.reshape(1, -1, 2).astype(np.float32)
    raw = np.stack([cv2.remap(m, pts[..., 0], pts[..., 1], cv2.INTER_LINEAR) for m in (mx, my)], -1).reshape(9, 6, 2)
    curved = corner_line_residual(raw) / float(np.linalg.norm(np.diff(raw, axis=1), axis=-1).mean())
    print(f"checkerboard line residual: {straight:.3f} of a square unwrapped, {curved:.3f} in the mirror image")
    assert straight < 0.045 and straight < 0.6 * curved

    # a model with the wrong centre bends the board more than the calibrated one
    wrong = dataclasses.replace(model, offset=(300.0 + 60, 40.0))
    mx, my = perspective_map(wrong, float(pano.bearing_rad[300]), np.deg2rad(-8), np.deg2rad(60), (800, 800))
    view = cv2.cvtColor(cv2.remap(image, mx, my, cv2.INTER_LINEAR), cv2.COLOR_BGR2GRAY)
    ok, bad = cv2.findChessboardCorners(view, (6, 9))
    if ok:
        bad = cv2.cornerSubPix(view, bad, (5, 5), (-1, -1), (3, 50, 0.01)).reshape(9, 6, 2)
        assert corner_line_residual(bad) / float(np.linalg.norm(np.diff(bad, axis=1), axis=-1).mean()) > straight


@needs_data
def test_the_outdoor_calibrations_load_and_unwrap() -> None:
    image = cv2.imread(str(OMNI / "outdoor_2022-07-07" / "example.jpg"))
    for name, offset in OUTDOOR_OFFSETS.items():
        model = load_omni_model(str(OMNI / "outdoor_2022-07-07" / name), offset)
        pano = model_panorama(model, 210, 460, 240, 1760)
        out = pano.unwrap(image)
        assert (out.reshape(-1, 3).max(1) > 0).mean() > 0.95, name  # the whole ring lies inside the frame
        assert pano.elevation_rad[0] > 0 > pano.elevation_rad[-1]


def test_a_bad_calibration_file_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "mei.yaml"
    bad.write_text("K: [1, 0, 3]\nD: [0, 0, 0, 0]\nXi: [1.5]\n")
    with pytest.raises(CalibrationError, match=r"mei.yaml: .*K needs 9"):
        load_omni_model(str(bad))
    with pytest.raises(CalibrationError, match=r"missing.txt: cannot read"):
        load_omni_model(str(tmp_path / "missing.txt"))
    (tmp_path / "x.yaml").write_text("ss: [2, 1, 2]\n")
    with pytest.raises(CalibrationError, match=r"x.yaml: invpol: missing"):
        load_omni_model(str(tmp_path / "x.yaml"))


@pytest.mark.skipif(not MODEL.exists() or not OMNI.exists(), reason="needs ../shared/models and omni_catadioptric")
def test_the_person_detector_finds_the_people_in_the_real_outdoor_mirror_image() -> None:
    """Two people stand clear in the outdoor mirror image (one walking on the left, one against
    the low sun on the right; others are a few pixels tall). Unwrapped with its OCamCalib model,
    YOLOX-Nano on tiles around the panorama finds both, once each."""
    from service.detect.detectors.onnx import OnnxDetector
    from service.detect.detectors.panorama_tiles import detect_panorama

    image = cv2.imread(str(OMNI / "outdoor_2022-07-07" / "example.jpg"))
    model = load_omni_model(str(OMNI / "outdoor_2022-07-07" / "scara.yaml"), OUTDOOR_OFFSETS["scara.yaml"])
    pano = model_panorama(model, 200, 500, 300, 1760)
    found = detect_panorama(OnnxDetector(str(MODEL), 416, 0.3).detect, pano.unwrap(image))
    centres = sorted(float(np.rad2deg(pano.bearing_of(b[0] + b[2] / 2))) for b in found.boxes)
    print(f"outdoor image: 2 people seen, {len(found)} found at bearings {[round(c) for c in centres]}")
    assert len(found) == 2 and centres[1] - centres[0] > 90  # two different people, far apart
    assert (found.boxes[:, 3] > 100).all()  # whole people (head to feet), not a leg


@needs_data
def test_fusewatch_unwrap_writes_the_panorama_and_the_lines_that_reproduce_it(tmp_path: Path) -> None:
    import subprocess
    import sys

    from tests.conftest import ROOT

    out = tmp_path / "pano.png"
    r = subprocess.run([sys.executable, "-m", "service.cli", "unwrap", str(INDOOR / "example.jpg"), "-o", str(out),
                        "--model", str(INDOOR / "calib_results.txt"), "--inner", "235", "--outer", "600", "--rows", "200"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    pano = cv2.imread(str(out))
    assert pano is not None and pano.shape == (200, 1760, 3)
    assert f'model = "{INDOOR / "calib_results.txt"}"' in r.stdout and "outer_px = 600.0" in r.stdout
    bad = subprocess.run([sys.executable, "-m", "service.cli", "unwrap", str(tmp_path / "none.jpg"), "-o", str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "none.jpg: not an image OpenCV can read" in bad.stderr
