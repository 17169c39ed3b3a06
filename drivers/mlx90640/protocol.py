"""The facts the MLX90640 driver relies on (docs/HARDWARE.md, "MLX90640", with where each was
read): its I2C address and registers, and the refresh rates. (The chess pattern in which its two
subpages each measure half the pixels is calibration.py's CHESS.)"""

from __future__ import annotations

import numpy as np

ADDRESS = 0x33
STATUS = 0x8000  # bits 0-2: the subpage last measured; bit 3: new data in RAM (cleared by the reader)
CONTROL = 0x800D  # bit 0: subpages; bits 7-9: refresh rate; bits 10-11: ADC resolution; bit 12: chess
RAM = 0x0400  # 768 pixel words, then the auxiliary words (Ta, Vdd, gain, compensation pixels)
RAM_WORDS = 832
EEPROM = 0x2400
EEPROM_WORDS = 832
NEW_DATA = 0x0008
CLEAR_NEW_DATA = 0x0030  # what to write to STATUS once the RAM is read (keeps overwrite enabled)
CHESS = 0x1000
SIZE = (32, 24)  # (w, h)
PIXELS = SIZE[0] * SIZE[1]

REFRESH_HZ = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)  # by the control register's code; each subpage at this rate
DEFAULT_CONTROL = 0x1901  # chess pattern, 18-bit ADC, 2 Hz, subpages on (the factory setting)


def refresh_code(rate_hz: float) -> int:
    return REFRESH_HZ.index(rate_hz)


def with_refresh(control: int, rate_hz: float) -> int:
    return (control & ~0x0380) | (refresh_code(rate_hz) << 7)


def signed(words: np.ndarray) -> np.ndarray:
    """16-bit words as the signed values the RAM holds."""
    wide = np.asarray(words).astype(np.int64)
    result: np.ndarray = wide - (wide > 32767) * 65536
    return result
