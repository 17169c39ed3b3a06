"""The UVC thermal drivers (FLIR Lepton on PureThermal, InfiRay P2 Pro / Topdon TC001) through
emulated cameras that hand the driver what V4L2 would: the cameras' own radiometry, a Lepton's
TLinear set-up and flat-field corrections, and the faults (short frames, stall, unplug)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from drivers.device import DeviceFault
from drivers.infiray.driver import Infiray, InfirayStep
from drivers.infiray.emulator import InfirayEmulator
from drivers.infiray.protocol import SIZE as INFIRAY_SIZE
from drivers.lepton.driver import Lepton, LeptonStep
from drivers.lepton.emulator import LeptonEmulator
from drivers.lepton.protocol import MODELS, RAD_TLINEAR_ENABLE, RAD_TLINEAR_RESOLUTION
from drivers.uvc import V4l2Camera, video_node
from schemas import ThermalFrame
from service import keys
from tests.helpers.steps import START_S, config, node, polls_for, until_flag


def uniform(size: tuple[int, int], celsius: float) -> np.ndarray:
    return np.full((size[1], size[0]), celsius, np.float32)




@pytest.mark.parametrize("model", ["3.5", "2.5"])
def test_a_lepton_is_put_in_tlinear_and_its_frames_are_its_own_temperatures(model: str) -> None:
    size = MODELS[model].size
    emu = LeptonEmulator(MODELS[model], lambda: uniform(size, 31.5), rate_hz=30, tlinear=False)
    step = LeptonStep(Lepton(name="thermal0", model=model), emu.open)  # type: ignore[arg-type]
    images = polls_for(step, 0.5)
    assert emu.controls[(RAD_TLINEAR_ENABLE.unit, RAD_TLINEAR_ENABLE.selector)] == b"\x01\x00\x00\x00"
    assert images and all(isinstance(e.body, ThermalFrame) for e in images)
    celsius = images[-1].body.celsius()  # type: ignore[union-attr]
    assert celsius.shape == (size[1], size[0])
    assert abs(float(np.median(celsius)) - 31.5) < 0.02 and float(np.std(celsius)) < 0.1  # its NETD, 50 mK
    assert step.info["tlinear"] is True and step.info["kelvin_per_count"] == 0.01 and not step.degraded


def test_a_lepton_at_0_1_k_a_count_and_one_without_radiometry() -> None:
    m = MODELS["3.5"]
    emu = LeptonEmulator(m, lambda: uniform(m.size, 20.0), rate_hz=30, tlinear=True)
    emu.controls[(RAD_TLINEAR_RESOLUTION.unit, RAD_TLINEAR_RESOLUTION.selector)] = b"\x00\x00\x00\x00"
    step = LeptonStep(Lepton(name="thermal0"), emu.open)  # type: ignore[arg-type]
    frame = polls_for(step, 0.3)[-1].body
    assert isinstance(frame, ThermalFrame) and frame.celsius_per_count == 0.1
    assert abs(float(np.median(frame.celsius())) - 20.0) < 0.1

    bare = LeptonEmulator(m, lambda: uniform(m.size, 20.0), rate_hz=30)
    del bare.controls[(RAD_TLINEAR_ENABLE.unit, RAD_TLINEAR_ENABLE.selector)]  # a Lepton 3.0: no RAD module
    step = LeptonStep(Lepton(name="thermal0"), bare.open)  # type: ignore[arg-type]
    assert polls_for(step, 0.3) and "not-radiometric" in step.degraded


def test_frames_during_a_lepton_flat_field_correction_are_dropped_and_counted() -> None:
    m = MODELS["3.5"]
    emu = LeptonEmulator(m, lambda: uniform(m.size, 25.0), rate_hz=30, ffc_every_s=1.0, tlinear=True)
    step = LeptonStep(Lepton(name="thermal0"), emu.open)  # type: ignore[arg-type]
    images = polls_for(step, 3.2)
    assert step.info["ffc"] >= 2 and step.info["ffc_frames"] >= 4  # three shutters of 0.4 s at 30 Hz, polled at 4 Hz
    assert len(images) + step.info["ffc_frames"] == emu.frames_served
    assert len(images) >= 0.55 * emu.frames_served  # the rest of the time it publishes


def test_uvc_faults_are_counted_and_said_within_a_second_and_the_camera_comes_back() -> None:
    m = MODELS["3.5"]
    emu = LeptonEmulator(m, lambda: uniform(m.size, 25.0), rate_hz=20, tlinear=True)
    step = LeptonStep(Lepton(name="thermal0"), emu.open)  # type: ignore[arg-type]
    assert polls_for(step, 0.3)
    emu.faults.short_frames = 3
    assert polls_for(step, 0.5)  # the stream goes on past torn frames
    assert step.decode_errors["short-frame"] == 3 and "expected 38400" in str(step.info["frame_problem"])

    emu.faults.stalled_until = time.monotonic() + 3.0  # still enumerated, sending nothing
    assert until_flag(step, "camera-unplugged") <= 1.0 and step.decode_errors["usb-timeout"] >= 1
    assert polls_for(step, 5.0) and not step.degraded  # reopened once it sends again

    emu.unplug()
    assert until_flag(step, "camera-unplugged") <= 1.0 and step.decode_errors["usb-unplugged"] >= 1
    assert not polls_for(step, 1.0)
    opens = emu.opens
    emu.replug()
    assert polls_for(step, 6.0) and not step.degraded and emu.opens == opens + 1
    step.close()


def test_an_infiray_frame_gives_the_lower_halfs_temperatures() -> None:
    scene = uniform(INFIRAY_SIZE, 24.0)
    scene[80:120, 100:140] = 34.0  # a warm face
    emu = InfirayEmulator(lambda: scene, rate_hz=50)
    step = InfirayStep(Infiray(name="thermal0"), emu.open)
    frame = polls_for(step, 0.3)[-1].body
    assert isinstance(frame, ThermalFrame) and frame.counts.shape == (192, 256) and frame.celsius_per_count == 1 / 64
    c = frame.celsius()
    assert abs(float(np.median(c[80:120, 100:140])) - 34.0) < 0.03 and abs(float(np.median(c[:60])) - 24.0) < 0.03


def test_an_infiray_in_its_picture_only_mode_is_said_and_reopened() -> None:
    """The camera's other stream (256x192, the picture only) or another camera on the same
    Realtek id: the frames are not the radiometric layout."""
    emu = InfirayEmulator(lambda: uniform(INFIRAY_SIZE, 24.0), rate_hz=25)
    whole = emu.frame
    emu.frame = lambda: whole()[: 256 * 192 * 2]
    step = InfirayStep(Infiray(name="thermal0"), emu.open)
    assert not polls_for(step, 3.6)
    assert "expected 196608" in str(step.info["frame_problem"]) and step.decode_errors["short-frame"] >= 50
    assert "no-frames" in step.degraded or step.decode_errors.get("silent", 0) >= 1
    emu.frame = whole
    assert polls_for(step, 5.0)


def test_a_camera_is_found_by_its_usb_ids_among_the_video_nodes(tmp_path: Path) -> None:
    """sysfs as the kernel lays it out: /sys/class/video4linux/videoN/device -> the USB interface,
    whose parent directory is the device with idVendor / idProduct / serial."""
    def camera(n: int, vid: str, pid: str, serial: str, index: str = "0") -> None:
        dev = tmp_path / "devices" / f"1-{n}"
        (dev / f"1-{n}:1.0").mkdir(parents=True)
        for name, value in (("idVendor", vid), ("idProduct", pid), ("serial", serial)):
            (dev / name).write_text(value + "\n")
        v = tmp_path / "class" / f"video{n}"
        v.mkdir(parents=True)
        (v / "index").write_text(index + "\n")
        (v / "device").symlink_to(dev / f"1-{n}:1.0")

    camera(0, "046d", "0825", "A")  # a webcam
    camera(2, "1e4e", "0100", "PT2-1", index="0")
    camera(3, "1e4e", "0100", "PT2-1", index="1")  # its metadata node
    camera(4, "1e4e", "0100", "PT2-2")
    assert video_node(0x1E4E, 0x0100, root=tmp_path / "class") == "/dev/video2"
    assert video_node(0x1E4E, 0x0100, "PT2-2", root=tmp_path / "class") == "/dev/video4"
    assert video_node(0x0BDA, 0x5830, root=tmp_path / "class") is None


def test_a_camera_that_is_not_there_is_a_fault_to_wait_out_not_a_crash(tmp_path: Path) -> None:
    with pytest.raises(DeviceFault) as fault:
        V4l2Camera(str(tmp_path / "video9"), "Y16 ", (160, 120), 8.7)  # OpenCV's V4L2 backend, no device
    assert fault.value.kind == "usb-unplugged"
    step = LeptonStep(Lepton(name="thermal0", device=str(tmp_path / "video9")),
                      lambda: V4l2Camera(str(tmp_path / "video9"), "Y16 ", (160, 120), 8.7))
    assert not polls_for(step, 0.3) and "camera-unplugged" in step.degraded
    assert Lepton(name="thermal0", device=str(tmp_path / "video9")).absent()


def test_fusion_says_so_when_the_thermal_camera_is_not_the_calibrated_size() -> None:
    cfg = config()
    fusion = node("fusion", cfg)
    fusion.now_s = START_S
    small = ThermalFrame.kelvin(np.full((120, 160), 30000, np.uint16), 0.01)  # a Lepton on a 320x240 calibration
    assert fusion.feed(keys.raw("thermal", "thermal0"), small, int(START_S * 1e9)) == []
    health = fusion.health()
    assert health.decode_errors == {"thermal-size": 1} and "thermal-size-mismatch" in health.degraded
    assert "160x120" in str(health.info["thermal_size_problem"])
