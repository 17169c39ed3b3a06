"""The RGB-D drivers on vendor SDKs (OAK-D through depthai, Orbbec through pyorbbecsdk): their
conversions, and the step they share through an emulated camera (frames, a stall, unplug and
replug). The SDKs are optional extras; their one-line errors are in test_rgbd_drivers.py."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

from drivers.oak.convert import intrinsics_of, person_boxes
from drivers.oak.driver import Oak
from drivers.orbbec.convert import color_bgr, depth_mm
from drivers.orbbec.driver import Orbbec
from drivers.rgbd_emulator import EmulatedRgbd
from drivers.rgbd_sdk import SdkRgbdStep
from drivers.sim.rgbd_source import SimRgbdSource
from schemas import RGBDFrame
from service.runtime import Context
from tests.helpers.steps import config, polls_for


def test_an_oaks_detections_become_person_boxes_in_colour_pixels() -> None:
    rows = [(0.1, 0.2, 0.3, 0.9, 0, 0.8), (0.5, 0.5, 0.6, 0.6, 56, 0.9), (0.9, -0.1, 1.2, 0.5, 0, 0.6)]
    boxes = person_boxes(rows, person_label=0, size=(640, 400))
    assert boxes.dtype == np.float32 and boxes.shape == (2, 5)  # the chair (56) is not a person
    assert np.allclose(boxes[0], [64, 80, 128, 280, 0.8])
    assert np.allclose(boxes[1], [576, 0, 64, 200, 0.6])  # clipped to the frame
    k = intrinsics_of([[452.1, 0, 318.2], [0, 451.7, 201.9], [0, 0, 1]])
    assert (k.fx, k.fy, k.cx, k.cy) == (452.1, 451.7, 318.2, 201.9)


def test_orbbec_colour_in_each_format_and_depth_in_its_units_become_bgr_and_mm() -> None:
    rng = np.random.default_rng(0)
    bgr = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    assert np.array_equal(color_bgr(bgr[:, :, ::-1].reshape(-1), "RGB", 64, 48), bgr)
    assert np.array_equal(color_bgr(bgr.reshape(-1), "BGR", 64, 48), bgr)
    smooth = cv2.GaussianBlur(bgr, (0, 0), 6)  # JPEG keeps a picture, not noise
    jpeg = cv2.imencode(".jpg", smooth, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].reshape(-1)
    decoded = color_bgr(jpeg, "MJPG", 64, 48)
    assert decoded is not None and np.abs(decoded.astype(int) - smooth).mean() < 3
    yuyv = cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_YUYV) if hasattr(cv2, "COLOR_BGR2YUV_YUYV") else None
    if yuyv is not None:
        assert color_bgr(yuyv.reshape(-1), "YUYV", 64, 48) is not None
    assert color_bgr(bgr.reshape(-1)[:-3], "RGB", 64, 48) is None and color_bgr(bgr.reshape(-1), "NV12", 64, 48) is None
    raw = np.array([[0, 4000], [1001, 65535]], np.uint16)
    assert np.array_equal(depth_mm(raw.view(np.uint8).reshape(-1), 2, 2, 1.0), raw)
    assert np.array_equal(depth_mm(raw.view(np.uint8).reshape(-1), 2, 2, 0.25), [[0, 1000], [250, 16384]])
    assert depth_mm(raw.view(np.uint8).reshape(-1)[:-2], 2, 2, 1.0) is None


@pytest.mark.parametrize("spec", [Oak(name="rgbd0"), Orbbec(name="rgbd0")], ids=["oak", "orbbec"])
def test_an_sdk_cameras_torn_frames_are_dropped_and_a_stall_or_unplug_said_within_a_second(spec: Oak | Orbbec) -> None:
    emu = EmulatedRgbd(SimRgbdSource(config()), rate_hz=30)
    step = SdkRgbdStep(spec, emu.open)
    frames = polls_for(step, 0.5)
    assert len(frames) >= 8 and all(isinstance(e.body, RGBDFrame) for e in frames)
    f = frames[-1].body
    assert isinstance(f, RGBDFrame) and f.depth is not None and f.depth.shape == f.color.shape[:2]
    assert f.intrinsics == emu.intrinsics and f.detections is None
    emu.faults.torn_frames = 2
    assert polls_for(step, 0.3) and step.decode_errors["short-frame"] == 2 and emu.opens == 1  # dropped, not reopened

    emu.faults.stalled_until = time.monotonic() + 2.5
    t0 = time.monotonic()
    while "no-frames" not in step.degraded and time.monotonic() - t0 < 2.0:
        step.poll(Context(now_ns=time.time_ns()))
    assert time.monotonic() - t0 <= 1.3  # silent for a second: said
    assert polls_for(step, 6.0) and not step.degraded

    emu.faults.unplugged = True
    t0 = time.monotonic()
    while "camera-unplugged" not in step.degraded and time.monotonic() - t0 < 2.0:
        step.poll(Context(now_ns=time.time_ns()))
    assert time.monotonic() - t0 <= 1.0 and step.decode_errors["usb-unplugged"] >= 1
    opens = emu.opens
    emu.faults.unplugged = False
    assert polls_for(step, 6.0) and not step.degraded and emu.opens == opens + 1
    step.close()
