"""The MLX90640 driver through an emulated sensor on the I2C bus: its EEPROM calibration (made
field by field as the datasheet lays it out) applied to each chess subpage, the subpages merged,
the faulty pixel filled, the vectorised equations against Adafruit's library's own, and the
faults (garbled reads, a stalled sensor, unplug and replug)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from drivers.i2c_bus import read_words
from drivers.mlx90640.calibration import library_extraction, read_calibration, subpage_celsius
from drivers.mlx90640.driver import Mlx90640, Mlx90640Step
from drivers.mlx90640.emulator import BROKEN_PIXEL, NOISE_K, Mlx90640Emulator
from drivers.mlx90640.protocol import ADDRESS, CONTROL, RAM, REFRESH_HZ, STATUS
from schemas import ThermalFrame
from service.config.load import ConfigError, load_config
from tests.helpers.steps import polls_for, until_flag


def scene() -> np.ndarray:
    s = np.full((24, 32), 23.0)
    s[6:18, 20:25] = 33.5  # someone (not beside the broken pixel, which is filled from its neighbours)
    return s




def test_the_eeprom_calibration_gives_the_scene_back_with_both_subpages_merged() -> None:
    emu = Mlx90640Emulator(scene)
    step = Mlx90640Step(Mlx90640(name="thermal0", rate_hz=16.0), lambda: emu)
    images = polls_for(step, 0.8)
    assert REFRESH_HZ[(emu.control >> 7) & 7] == 16.0 and emu.control & 0x1000  # the rate set, chess mode
    assert len(images) >= 8 and step.info["subpages"] >= len(images)  # a frame a subpage once both are in
    frame = images[-1].body
    assert isinstance(frame, ThermalFrame) and frame.counts.shape == (24, 32)
    err = frame.celsius() - scene()
    assert np.sqrt(np.mean(err ** 2)) < 1.5 * NOISE_K  # every pixel, either subpage: the sensor's noise
    r, c = divmod(BROKEN_PIXEL, 32)
    assert step.info["faulty_pixels"] == 1 and abs(float(frame.celsius()[r, c]) - 23.0) < 0.5  # filled from around it
    assert abs(float(step.info["ambient_c"]) - 32.0) < 0.05
    step.close()


@pytest.mark.parametrize("word, value", [(60, 0x40 << 8 | 0x10), (61, 0xF0F8), (62, 0x0C08), (63, 0x1321),
                                         (53, 0x6A5B), (10, 0x0800)],
                         ids=["KsTa-TGC", "KsTo-1", "KsTo-2", "corner-temperatures", "IL-chess", "calibration-mode"])
def test_the_vectorised_equations_are_the_librarys_own(word: int, value: int) -> None:
    """The same EEPROM and RAM through Adafruit's per-pixel loop and through numpy, with each
    of the terms the emulator's unit leaves at zero switched on in turn."""
    emu = Mlx90640Emulator(scene)
    emu.eeprom[word] = value
    cal = read_calibration(emu, ADDRESS)
    lib = library_extraction(emu, ADDRESS)
    for _ in range(2):
        deadline = time.monotonic() + 3
        while not read_words(emu, ADDRESS, STATUS, 1)[0] & 8 and time.monotonic() < deadline:
            time.sleep(0.01)
        status = int(read_words(emu, ADDRESS, STATUS, 1)[0])
        ram, control = read_words(emu, ADDRESS, RAM, 832), int(read_words(emu, ADDRESS, CONTROL, 1)[0])
        emu.writeto(ADDRESS, bytes([0x80, 0x00, 0x00, 0x30]))
        ours, ta = subpage_celsius(ram, control, status & 1, cal)
        theirs = [np.nan] * 768
        frame = [int(x) for x in ram] + [control, status & 1]
        assert abs(lib._GetTa(frame) - ta) < 1e-9
        lib._CalculateTo(frame, 0.95, lib._GetTa(frame) - 8, theirs)
        got = np.isfinite(ours)
        assert got.sum() == 383 + (status & 1) or got.sum() == 384 - (status & 1)  # half, less the broken one
        assert np.allclose(np.array(theirs)[got], ours[got], rtol=0, atol=1e-9)


def test_a_garbled_read_is_dropped_a_stalled_sensor_said_and_an_unplugged_one_waited_for() -> None:
    emu = Mlx90640Emulator(scene)
    step = Mlx90640Step(Mlx90640(name="thermal0", rate_hz=16.0), lambda: emu)
    assert polls_for(step, 0.5)
    emu.faults.garbled_reads = 2
    assert polls_for(step, 0.6)  # goes on past them
    assert step.decode_errors["bad-frame"] == 2

    emu.faults.stalled = True  # answers, measures nothing: said within its silence (1 s at 16 Hz)
    assert until_flag(step, "no-frames", 2.0) <= 1.2
    emu.faults.stalled = False
    assert polls_for(step, 5.0) and "no-frames" not in step.degraded

    emu.unplug()
    assert until_flag(step, "sensor-unplugged", 2.0) <= 1.0 and step.decode_errors["sensor-unplugged"] >= 1
    emu.replug()  # a power cycle: back at its factory 2 Hz until the driver sets it again
    assert polls_for(step, 6.0) and not step.degraded
    assert REFRESH_HZ[(emu.control >> 7) & 7] == 16.0 and step.info["faulty_pixels"] == 1  # not counted twice
    step.close()


def test_a_rate_the_sensor_does_not_have_is_one_line(tmp_path: object) -> None:
    from pathlib import Path

    path = Path(str(tmp_path)) / "mlx.toml"
    path.write_text('[[sensors]]\nname = "thermal0"\nkind = "mlx90640"\nrate_hz = 3\n')
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert "rate_hz" in str(err.value) and "0.5, 1, 2, 4, 8, 16, 32, 64 Hz" in str(err.value)
