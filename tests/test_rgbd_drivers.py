"""The RGB-D drivers' conversion (their SDKs are optional) on the real Kinect frame of
../shared/data/rgbd_kinect_pcl, and the one-line errors when a driver's library is missing."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from drivers.kinect.convert import KINECT_INTRINSICS, kinect_frame
from drivers.realsense.convert import realsense_frame
from schemas import FusedFrame, Header, People, RGBDFrame, decode, encode
from schemas.messages import KinectDepthModel
from service import keys
from service.config import FusewatchConfig
from tests.conftest import MODEL, ROOT, SHARED, requires_model
from tests.helpers.steps import START_S, node, only

FIVE = SHARED / "data" / "rgbd_kinect_pcl" / "five_people"
pytestmark = pytest.mark.skipif(not FIVE.is_dir(), reason=f"the Kinect frame is not at {FIVE}")


def real_frame() -> tuple[np.ndarray, np.ndarray]:
    rgb = cv2.cvtColor(cv2.imread(str(FIVE / "five_people_rgb.png")), cv2.COLOR_BGR2RGB)
    depth_mm = cv2.imread(str(FIVE / "five_people_depth_mm.png"), cv2.IMREAD_UNCHANGED)
    assert rgb.shape == (480, 640, 3) and depth_mm.dtype == np.uint16
    return rgb, depth_mm


def kinect_raw(depth_mm: np.ndarray, model: KinectDepthModel) -> np.ndarray:
    """What the camera would have sent for this scene: 11-bit values, 2047 where it saw nothing."""
    z = np.where(depth_mm > 0, depth_mm / 1000.0, 1.0)
    return np.where(depth_mm > 0, np.round(model.from_m(z)), model.invalid_raw).astype(np.uint16)


def roundtrip(frame: RGBDFrame) -> RGBDFrame:
    return decode(encode(frame, Header(robot="r", source="rgbd0", stamp_ns=1)), RGBDFrame).body


def test_a_kinect_frame_registered_in_mm_keeps_every_reading() -> None:
    rgb, depth_mm = real_frame()
    frame = roundtrip(kinect_frame(rgb, depth_mm, registered=True))
    assert np.array_equal(frame.color, rgb[:, :, ::-1])  # published as BGR
    d = frame.depth_m()
    assert d is not None and np.array_equal(np.isnan(d), depth_mm == 0)
    assert np.nanmax(np.abs(d - depth_mm / 1000.0)) < 1e-6
    assert frame.intrinsics == KINECT_INTRINSICS


def test_a_kinect_frame_in_raw_11_bit_depth_decodes_with_the_units_model() -> None:
    rgb, depth_mm = real_frame()
    model = KinectDepthModel(k1=1.18, k2=2842.5, k3=0.1236)  # this unit's, not the default
    z = np.where(depth_mm > 0, depth_mm / 1000.0, np.nan).astype(np.float32)
    frame = roundtrip(kinect_frame(rgb, kinect_raw(depth_mm, model), registered=False, model=model))
    assert frame.depth_encoding == "kinect_raw" and frame.kinect_model == model
    d = frame.depth_m()
    assert d is not None
    assert np.array_equal(np.isnan(d), depth_mm == 0)
    ok = (depth_mm > 0) & (depth_mm < 8000)
    rel = np.abs(d[ok] - z[ok]) / z[ok]
    assert np.median(rel) < 0.005 and rel.max() < 0.03  # the 11-bit steps, coarser far away


def test_a_realsense_frame_in_its_depth_units_is_published_in_mm() -> None:
    rgb, depth_mm = real_frame()
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    k = KINECT_INTRINSICS
    same = realsense_frame(bgr, depth_mm, 0.001, k)
    assert np.array_equal(same.depth, depth_mm)
    finer = np.clip(depth_mm.astype(np.uint32) * 10, 0, 65535).astype(np.uint16)  # a D405 counts 0.1 mm
    frame = realsense_frame(bgr, finer, 0.0001, k)
    ok = depth_mm.astype(np.uint32) * 10 <= 65535
    assert np.array_equal(frame.depth[ok], depth_mm[ok])


@requires_model()
def test_people_on_the_real_kinect_frame_through_fusion_and_detection() -> None:
    """Five people walk the corridor (PCL's test asserts five); the ONNX model on the fused frame
    finds the three nearer ones (the two farthest are too small for yolox-nano), each with a
    distance from the Kinect's depth in the 1.7-9.8 m the frame holds."""
    cfg = FusewatchConfig.model_validate({
        "sensors": [{"kind": "kinect", "name": "rgbd0"}],
        "workers": {"radar": {"enabled": False},
                    "detect": {"detector": "onnx", "model": str(MODEL), "laser": None, "radar_targets": False,
                               "min_hits": 1}}})
    fusion, detect = node("fusion", cfg), node("detect", cfg)
    rgb, depth_mm = real_frame()
    frame = kinect_frame(rgb, kinect_raw(depth_mm, KinectDepthModel()), registered=False)
    people: People | None = None
    for k in range(3):  # a still frame three times: tracks confirm
        fusion.now_s = detect.now_s = START_S + k / 30
        (fused,) = fusion.feed(keys.raw("rgbd", "rgbd0"), frame)
        assert isinstance(fused.body, FusedFrame) and fused.body.thermal_c is None
        people = only(detect.feed(fused.key, fused.body, fused.stamp_ns), keys.PEOPLE).body  # type: ignore[assignment]
    assert people is not None
    distances = [p.distance_m for p in people.people if p.distance_m is not None]
    assert len(people.people) >= 3 and len(distances) == len(people.people)
    assert all(1.6 < d < 10.0 for d in distances)


@pytest.mark.parametrize(("kind", "module", "hint"), [("kinect", "freenect", "python3-freenect"),
                                                      ("realsense", "pyrealsense2", "fusewatch[realsense]"),
                                                      ("oak", "depthai", "fusewatch[oak]"),
                                                      ("orbbec", "pyorbbecsdk", "fusewatch[orbbec]")])
def test_a_driver_without_its_library_says_what_to_install(tmp_path: Path, kind: str, module: str, hint: str) -> None:
    if importlib.util.find_spec(module) is not None:
        pytest.skip(f"{module} is installed here")
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[[sensors]]\nname = "rgbd0"\nkind = "{kind}"\n[[sensors]]\nname = "thermal0"\nkind = "sim_thermal"\n'
                   "[workers.radar]\nenabled = false\n[workers.detect]\nlaser = \"\"\nradar_targets = false\n")
    # config check lists problems on stdout (exit 1); run refuses to start with one line (exit 2)
    for args, code in ((["config", "check", str(cfg)], 1), (["run", "--config", str(cfg)], 2)):
        run = subprocess.run([sys.executable, "-m", "service.cli", *args], cwd=ROOT, capture_output=True, text=True, timeout=60)
        lines = (run.stdout if code == 1 else run.stderr).strip().splitlines()
        assert run.returncode == code and len(lines) == 1, run.stdout + run.stderr
        assert module in lines[0] and hint in lines[0] and "rgbd0" in lines[0]
