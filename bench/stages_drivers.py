"""The newer drivers' own work on one frame: a Lepton's and an InfiRay's counts out of the UVC
buffer, an MLX90640 subpage through its EEPROM calibration (beside Adafruit's per-pixel loop on
the same RAM), an Orbbec frame's colour and depth conversion."""

from __future__ import annotations

import time

import numpy as np

from bench.harness import register


def _uniform(size: tuple[int, int], celsius: float) -> np.ndarray:
    return np.full((size[1], size[0]), celsius, np.float32)


@register("lepton_frame", iterations=2000)
def lepton_frame():
    """A Lepton 3.5's Y16 buffer (160x120) to the ThermalFrame it publishes."""
    from drivers.lepton.driver import Lepton, LeptonStep
    from drivers.lepton.emulator import LeptonEmulator
    from drivers.lepton.protocol import MODELS
    from schemas import ThermalFrame

    m = MODELS["3.5"]
    emu = LeptonEmulator(m, lambda: _uniform(m.size, 30.0), rate_hz=1000, tlinear=True)
    step = LeptonStep(Lepton(name="thermal0"), emu.open)
    raw = emu.read()
    assert raw is not None
    return (lambda: ThermalFrame.kelvin(step.counts(raw), 0.01)), {}


@register("infiray_frame", iterations=2000)
def infiray_frame():
    """An InfiRay P2 Pro's 256x384 YUYV buffer to the ThermalFrame of its lower half."""
    from drivers.infiray.driver import Infiray, InfirayStep
    from drivers.infiray.emulator import InfirayEmulator
    from drivers.infiray.protocol import KELVIN_PER_COUNT, SIZE
    from schemas import ThermalFrame

    emu = InfirayEmulator(lambda: _uniform(SIZE, 30.0), rate_hz=1000)
    step = InfirayStep(Infiray(name="thermal0"), emu.open)
    raw = emu.read()
    assert raw is not None
    return (lambda: ThermalFrame.kelvin(step.counts(raw), KELVIN_PER_COUNT)), {}


@register("mlx90640_subpage", iterations=1000)
def mlx90640_subpage():
    """One MLX90640 subpage's temperatures from its RAM and EEPROM calibration (numpy), beside
    Adafruit's per-pixel Python loop on the same RAM (library_loop_ms)."""
    from drivers.i2c_bus import read_words
    from drivers.mlx90640.calibration import library_extraction, subpage_celsius
    from drivers.mlx90640.emulator import Mlx90640Emulator
    from drivers.mlx90640.protocol import ADDRESS, CONTROL, RAM

    emu = Mlx90640Emulator(lambda: _uniform((32, 24), 30.0))
    time.sleep(0.6)  # a subpage measured at the factory 2 Hz
    ram, control = read_words(emu, ADDRESS, RAM, 832), int(read_words(emu, ADDRESS, CONTROL, 1)[0])
    lib = library_extraction(emu, ADDRESS)
    frame = [int(x) for x in ram] + [control, 0]

    def library_loop_ms() -> float:
        out = [0.0] * 768
        t0 = time.perf_counter()
        for _ in range(100):
            lib._CalculateTo(frame, 0.95, lib._GetTa(frame) - 8, out)
        return round((time.perf_counter() - t0) / 100 * 1000, 4)

    return (lambda: subpage_celsius(ram, control, 0, emu.cal)), {"library_loop_ms": library_loop_ms}


@register("orbbec_frame", iterations=500)
def orbbec_frame():
    """An Orbbec 640x480 RGB colour frame and Y16 depth (1 mm a unit) to BGR8 and mm."""
    from drivers.orbbec.convert import color_bgr, depth_mm

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, 640 * 480 * 3, dtype=np.uint8)
    depth = rng.integers(0, 8000, 640 * 480, dtype=np.uint16).view(np.uint8)
    return (lambda: (color_bgr(rgb, "RGB", 640, 480), depth_mm(depth, 640, 480, 1.0))), {}
