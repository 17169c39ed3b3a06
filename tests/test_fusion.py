"""Fusion: calibration on the simulator's target recovers the true rig; registration lands on people."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import cv2
import numpy as np
import pytest

from drivers.sim import rig
from drivers.sim.frames import make_cache, rgbd_frame
from drivers.sim.render import Layers, draw_people, rgb_view, thermal_view
from drivers.sim.scene import build_scene
from schemas.messages import KinectDepthModel, mm_to_m
from service.config import SimScene
from service.config.forms import all_forms, parse_form
from service.errors import CalibrationError
from service.fusion.calibrate import Skipped, fit, measure_pair
from service.fusion.calibration import load_calibration
from service.fusion.pairing import PairingBuffer
from service.fusion.register import Registrar
from service.fusion.thermal_model import PAPER_TABLE2, SIM_RIG, ThermalModel
from service.fusion.unified import T_MAX_C, T_MIN_C, thermal_u8, unify
from service.tools.calibrate import sim_pairs
from tests.conftest import ROOT


@pytest.fixture(scope="module")
def calibrated() -> ThermalModel:
    rows, skipped = [], []
    for name, color, depth, thermal in sim_pairs(seed=7, per_distance=5):
        r = measure_pair(name, color, depth, thermal, (320, 240))
        (skipped if isinstance(r, Skipped) else rows).append(r)
    assert len(rows) >= 20
    return fit(rows, skipped, (320, 240)).model


def test_calibration_recovers_the_simulators_rig(calibrated) -> None:
    true = SIM_RIG
    assert abs(calibrated.rotation_rad - true.rotation_rad) <= 0.005
    assert abs(calibrated.magnification / true.magnification - 1) <= 0.005
    assert abs(calibrated.h_px - true.h_px) <= 1.0
    for d in np.linspace(0.5, 5.0, 10):
        assert abs(calibrated.v(d) - true.v(d)) <= 1.0, d


def test_registered_thermal_lands_on_the_true_person_pixels(calibrated) -> None:
    scene = build_scene(SimScene())
    rc = make_cache(rgb_view(), scene, True, False)
    reg = Registrar(calibrated, rig.RGB_SIZE)
    errors = []
    for i, t in enumerate((2.0, 5.0, 9.0, 13.0)):
        _, depth, ids = rgbd_frame(scene, rc, t, i)
        tids = np.zeros((240, 320), np.uint8)
        draw_people(thermal_view(), Layers(ids=tids), scene.people(t), scene.ambient_c)
        warped = reg.warp(tids.astype(np.float32), mm_to_m(depth), cv2.INTER_NEAREST)
        for pid in np.unique(ids[ids > 0]):
            # distance from each registered thermal pixel of the person to the person's RGB pixels
            to_person = cv2.distanceTransform((ids != pid).astype(np.uint8), cv2.DIST_L2, 3)
            landed = to_person[warped == pid]
            if landed.size > 500:
                errors.append(landed)
    assert len(errors) >= 8
    all_err = np.concatenate(errors)
    assert np.median(all_err) <= 1.0
    assert np.percentile(all_err, 90) <= 3.0


def paper_place(q: np.ndarray, d_m: float) -> np.ndarray:
    """Table 2's procedure, step by step as the paper describes it: rotate the thermal image by
    the slope difference about its centre, resize by the magnification, shift by the corrections."""
    m = PAPER_TABLE2
    rot = cv2.getRotationMatrix2D((160.0, 120.0), -math.degrees(m.rotation_rad), 1.0)
    rotated = rot @ np.array([q[0], q[1], 1.0])
    v = 103.77 - 20.44 / d_m  # the parallax fit of Table 2's vertical corrections (service/fusion/thermal_model.py)
    return rotated * m.magnification + np.array([m.h_px, v])


@pytest.mark.parametrize("q, d", [((160, 120), 2.5), ((40, 30), 1.0), ((300, 200), 0.5), ((250, 60), 2.0)])
def test_table2_calibration_puts_a_hot_spot_where_the_paper_does(q, d) -> None:
    reg = Registrar(PAPER_TABLE2, (640, 480), step=1)
    thermal = np.full((240, 320), 20.0, np.float32)
    cv2.circle(thermal, q, 2, 80.0, -1)
    out = reg.warp(thermal, np.full((480, 640), d, np.float32))
    hot = np.argwhere(np.nan_to_num(out) > 50)
    got = hot.mean(axis=0)[::-1]
    want = paper_place(np.asarray(q, float), d)
    assert np.hypot(*(got - want)) <= 1.0
    assert np.isnan(out[0, 0])  # the paper's thermal field covers only the middle of the RGB frame
    table2 = {2.5: 95.591, 1.0: 83.326, 0.5: 62.719}
    if d in table2:
        assert abs(PAPER_TABLE2.v(d) - table2[d]) < 0.2


def test_registration_uses_depth_per_pixel() -> None:
    reg = Registrar(SIM_RIG, (640, 480), step=1)
    thermal = np.tile(np.arange(240, dtype=np.float32)[:, None], (1, 320))  # value = thermal row
    near = reg.warp(thermal, np.full((480, 640), 0.5, np.float32))
    far = reg.warp(thermal, np.full((480, 640), 5.0, np.float32))
    shift = float(np.nanmedian(far[200:280, 300:340] - near[200:280, 300:340]))
    # v(0.5) - v(5) = c (1/5 - 1/0.5) = -36 px in RGB, i.e. about 18 thermal rows
    assert shift == pytest.approx((SIM_RIG.v(0.5) - SIM_RIG.v(5.0)) / SIM_RIG.magnification, abs=0.5)


def test_kinect_raw_lookup_matches_the_model() -> None:
    raw = np.array([[600, 800, 1000, 2047]], np.uint16)
    d = KinectDepthModel().to_m(raw)
    assert d[0, 0] == pytest.approx(0.1236 * math.tan(600 / 2842.5 + 1.1863), rel=1e-5)
    assert math.isnan(d[0, 3])


def test_pairing_takes_the_latest_thermal_at_or_before_and_says_why() -> None:
    buf: PairingBuffer[str] = PairingBuffer(max_skew_ns=80_000_000)
    assert buf.pair(1_000).outcome == "no-thermal"
    buf.add(0, "a")
    buf.add(115_000_000, "b")
    # b is nearer, but captured after: which was paired would depend on which arrived first
    first = buf.pair(100_000_000)
    assert first.item == "a" and first.outcome == "paired" and first.skew_ns == -100_000_000
    assert buf.pair(115_000_000).item == "b" and buf.pair(120_000_000).outcome == "reused"
    assert buf.pair(400_000_000).outcome == "skew"
    late = PairingBuffer[str](max_skew_ns=80_000_000)
    late.add(30_000_000, "e")
    assert late.pair(0).item == "e"  # every buffered frame newer: the oldest of them
    assert set(buf.counts) == {"no-thermal", "paired", "reused", "skew"}


def test_all_unified_forms() -> None:
    forms = all_forms()
    assert len(forms) == 26 and len({str(f) for f in forms}) == 26  # the paper's 26 forms
    assert str(parse_form("gray:0.3")) == "gray:0.3" and str(parse_form("rgbdt:gray")) == "rgbdt:gray"
    color = np.full((48, 64, 3), 100, np.uint8)
    thermal = np.full((48, 64), 40.0, np.float32)
    thermal[:4] = np.nan
    for f in forms:
        u = unify(f, color, thermal, np.ones((48, 64), np.float32))
        assert u.shape[:2] == (48, 64) and u.dtype == np.uint8
    g = unify(parse_form("gray:0.3"), color, thermal)
    assert g[10, 10] == round(0.7 * 100 + 0.3 * 255) and g[0, 0] == 70
    # a pixel with no reading (NaN) is 0, the window's coldest, in the vectorised columns and the tail alike
    odd = np.full((5, 37), 30.0, np.float32)
    odd[:, 1::2] = np.nan
    t8 = thermal_u8(odd, odd.shape)
    assert (t8[:, 1::2] == 0).all() and (t8[:, ::2] == round((30.0 - T_MIN_C) * 255 / (T_MAX_C - T_MIN_C))).all()
    with pytest.raises(ValueError, match="0.1 to 0.9"):
        parse_form("gray:1.5")


def test_a_bad_calibration_file_names_the_field(tmp_path) -> None:
    p = tmp_path / "cal.json"
    p.write_text(json.dumps({"format": "fusewatch-calibration/1", "version": "v1",
                             "thermal": {"rotation_rad": 0, "magnification": "big", "h_px": 1, "v_inf_px": 1, "c_pxm": 1}}))
    with pytest.raises(CalibrationError, match=r"cal.json: thermal.magnification: missing or not a finite number"):
        load_calibration(p)
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[workers.fusion]\ncalibration = "{p}"\n')
    r = subprocess.run([sys.executable, "-m", "service.cli", "config", "check", str(cfg)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert r.stdout.strip().splitlines() == [f"{p}: thermal.magnification: missing or not a finite number (got 'big')"]
    r = subprocess.run([sys.executable, "-m", "service.cli", "run", "--config", str(cfg)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "thermal.magnification" in r.stderr  # cannot start: not a crash to retry


def test_calibrate_command_writes_a_file_the_worker_reads(tmp_path) -> None:
    out = tmp_path / "cal.json"
    r = subprocess.run([sys.executable, "-m", "service.cli", "calibrate", "thermal", "--sim", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "magnification" in r.stdout and "v(d) =" in r.stdout and "eq. (2)" in r.stdout
    cal = load_calibration(out)
    assert cal.thermal is not None and abs(cal.thermal.magnification - SIM_RIG.magnification) < 0.01
    assert cal.doc["thermal"]["rows"] and "residuals_px" in cal.doc["thermal"]


def _board_view(k: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, size: tuple[int, int], invert: bool) -> np.ndarray:
    """A 7x6-square checkerboard (30 mm squares) seen by a pinhole camera."""
    sq, nx, ny = 0.03, 7, 6
    board = np.zeros((ny * 40, nx * 40), np.uint8)
    for j in range(ny):
        for i in range(nx):
            if (i + j) % 2 == 0:
                board[j * 40:(j + 1) * 40, i * 40:(i + 1) * 40] = 255
    board = cv2.copyMakeBorder(board, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)
    corners = np.array([[-sq, -sq, 0], [(nx + 1) * sq, -sq, 0], [(nx + 1) * sq, (ny + 1) * sq, 0], [-sq, (ny + 1) * sq, 0]],
                       np.float32)
    img_pts, _ = cv2.projectPoints(corners, rvec, tvec, k, None)
    src = np.array([[0, 0], [board.shape[1], 0], [board.shape[1], board.shape[0]], [0, board.shape[0]]], np.float32)
    h = cv2.getPerspectiveTransform(src, img_pts.reshape(4, 2).astype(np.float32))
    out = cv2.warpPerspective(board, h, size, borderValue=128)
    return 255 - out if invert else out  # a heated board: the warm squares are the bright ones in thermal


def test_checkerboard_route_recovers_the_baseline() -> None:
    from service.fusion.calibrate import checkerboard

    k_rgb = np.array([[420, 0, 320], [0, 420, 240], [0, 0, 1]], float)
    k_th = np.array([[214, 0, 160], [0, 214, 120], [0, 0, 1]], float)
    baseline = np.array([0.0, -0.05, 0.0])  # thermal camera 5 cm above
    rgb, th = [], []
    rng = np.random.default_rng(0)
    for _ in range(8):
        rvec = rng.uniform(-0.3, 0.3, 3)
        tvec = np.array([rng.uniform(-0.15, 0.05), rng.uniform(-0.15, 0.05), rng.uniform(0.6, 1.0)])
        rgb.append(cv2.cvtColor(_board_view(k_rgb, rvec, tvec, (640, 480), False), cv2.COLOR_GRAY2BGR))
        th.append(_board_view(k_th, rvec, tvec - baseline, (320, 240), True))
    out = checkerboard(rgb, th, (6, 5), 0.03)
    assert out["pairs"] >= 6
    assert out["rms_px"]["stereo"] < 1.0
    t = np.asarray(out["T_m"])
    assert t[1] == pytest.approx(0.05, abs=0.005)  # the 5 cm vertical baseline
    assert np.linalg.norm(t - (-baseline)) < 0.03
