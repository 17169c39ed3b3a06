"""An emulated MLX90640 on an I2C bus: what LinuxI2C would hand the driver.

Its EEPROM is made here, field by field as the datasheet lays it out (section 11.1), from the
parameters of a plausible unit: per-pixel offsets, sensitivities and Kta that vary row by row,
column by column and pixel by pixel, and one broken pixel. Its RAM is a scene of temperatures
turned into the counts that calibration gives back: the datasheet's equations inverted, with
the sensor's noise. Subpages alternate at the refresh rate the control register sets, in the
chess pattern, and the status register says when one is ready, as the sensor's does.

The inverse holds for the parameters chosen here (no KsTo, KsTa or TGC terms, the chess
calibration mode), which keep it in closed form; the driver's calibration applies them all.
Faults on demand: unplugged (no ACK), stalled (no new data), garbled reads.
"""

from __future__ import annotations

import errno
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drivers.i2c_bus import bus_fault
from drivers.mlx90640.protocol import (
    ADDRESS,
    CHESS,
    CONTROL,
    DEFAULT_CONTROL,
    EEPROM,
    EEPROM_WORDS,
    NEW_DATA,
    PIXELS,
    RAM,
    RAM_WORDS,
    REFRESH_HZ,
    SIZE,
    STATUS,
)
from schemas.messages import ZERO_CELSIUS_K

NOISE_K = 0.1  # its noise at a few hertz
AMBIENT_C = 32.0  # the sensor's own temperature (it runs warm on a Pi)
BROKEN_PIXEL = 300


def _nibbles(values: np.ndarray) -> np.ndarray:
    """Signed 4-bit values packed four to a word, lowest nibble first."""
    v = (values.astype(np.int64) & 0xF).reshape(-1, 4)
    return (v[:, 0] | v[:, 1] << 4 | v[:, 2] << 8 | v[:, 3] << 12).astype(np.uint16)


def synthetic_eeprom(seed: int) -> np.ndarray:
    """832 EEPROM words of a plausible unit (the datasheet's layout)."""
    rng = np.random.default_rng(seed)
    ee = np.zeros(EEPROM_WORDS, np.int64)
    ee[7:10] = rng.integers(0, 65536, 3)  # the device id
    ee[16] = 4 << 12 | 2 << 8 | 2 << 4 | 0  # alphaPTAT 9; offset row / column scales 2, remainder 0
    ee[17] = -80 & 0xFFFF  # offset reference
    ee[18:24] = _nibbles(rng.integers(-3, 4, 24))  # offset by row
    ee[24:32] = _nibbles(rng.integers(-3, 4, 32))  # ... by column
    ee[32] = 6 << 12 | 2 << 8 | 2 << 4 | 0  # alpha scale 2**36; row / column scales 2
    ee[33] = 12000  # alpha reference: 1.75e-7
    ee[34:40] = _nibbles(rng.integers(-4, 5, 24))
    ee[40:48] = _nibbles(rng.integers(-4, 5, 32))
    ee[48] = 6000  # gain
    ee[49] = 12200  # VPTAT25
    ee[50] = (5 & 0x3F) << 10 | (336 & 0x3FF)  # KvPTAT 5/4096, KtPTAT 42
    ee[51] = (-100 & 0xFF) << 8 | 0x60  # Kvdd -3200, Vdd25 -13312
    ee[52] = 0x5555  # Kv, the same in the four row / column parities
    ee[54] = 60 << 8 | 55  # Kta of odd / even rows and columns
    ee[55] = 50 << 8 | 65
    ee[56] = 2 << 12 | 8 << 8 | 6 << 4 | 0  # 18-bit ADC calibrated; Kv scale 8; Kta scales 14, 0
    pixel = ((rng.integers(-20, 21, PIXELS) & 0x3F) << 10 | (rng.integers(-20, 21, PIXELS) & 0x3F) << 4
             | (rng.integers(-3, 4, PIXELS) & 0x7) << 1)
    pixel[pixel == 0] = 1 << 4  # a zero word is a broken pixel: only the one chosen
    pixel[BROKEN_PIXEL] = 0
    ee[64:] = pixel
    return ee.astype(np.uint16)


@dataclass
class MlxFaults:
    unplugged: bool = False  # no ACK
    stalled: bool = False  # answers, measures nothing new
    garbled_reads: int = 0  # the next N RAM reads return noise


class Mlx90640Emulator:
    """The sensor behind a busio.I2C-like bus. ``scene_c()`` gives the temperatures it sees now,
    float [24, 32] °C."""

    def __init__(self, scene_c: Callable[[], np.ndarray], seed: int = 1) -> None:
        from drivers.mlx90640.calibration import read_calibration

        self.scene_c = scene_c
        self.rng = np.random.default_rng(seed)
        self.eeprom = synthetic_eeprom(seed)
        self.ram = np.zeros(RAM_WORDS, np.uint16)
        self.control, self.status = DEFAULT_CONTROL, 0
        self.faults = MlxFaults()
        self.lock = threading.Lock()
        self.started, self.measured = time.monotonic(), 0
        self.cal = read_calibration(self, ADDRESS)  # the library reads this EEPROM as the driver's will
        self.subpages_served = 0

    # --- what the bus carries ------------------------------------------------------------------
    def try_lock(self) -> bool:
        return True

    def unlock(self) -> None:
        pass

    def writeto(self, address: int, buffer: bytes | bytearray, *, start: int = 0, end: int | None = None) -> None:
        data = bytes(buffer[start:end])
        self._ack(address)
        if len(data) == 4:
            register, value = data[0] << 8 | data[1], data[2] << 8 | data[3]
            with self.lock:
                if register == CONTROL:
                    self.control = value
                elif register == STATUS:
                    self.status = (self.status & ~NEW_DATA) if not value & NEW_DATA else self.status

    def readfrom_into(self, address: int, buffer: bytearray, *, start: int = 0, end: int | None = None) -> None:
        self._ack(address)
        stop = len(buffer) if end is None else end
        buffer[start:stop] = bytes(stop - start)

    def writeto_then_readfrom(self, address: int, out_buffer: bytes | bytearray, in_buffer: bytearray, *,
                              out_start: int = 0, out_end: int | None = None, in_start: int = 0,
                              in_end: int | None = None) -> None:
        self._ack(address)
        out = bytes(out_buffer[out_start:out_end])
        register, stop = out[0] << 8 | out[1], len(in_buffer) if in_end is None else in_end
        words = self._words(register, (stop - in_start) // 2)
        in_buffer[in_start:stop] = words.astype(">u2").tobytes()

    def _ack(self, address: int) -> None:
        if self.faults.unplugged or address != ADDRESS:
            raise bus_fault(OSError(errno.EREMOTEIO, "Remote I/O error"), "/dev/i2c-1 (emulated)")

    def _words(self, register: int, count: int) -> np.ndarray:
        with self.lock:
            self._measure()
            if register == STATUS:
                return np.array([self.status], np.uint16)
            if register == CONTROL:
                return np.array([self.control], np.uint16)
            if EEPROM <= register < EEPROM + EEPROM_WORDS:
                return self.eeprom[register - EEPROM:register - EEPROM + count]
            if RAM <= register < RAM + RAM_WORDS:
                if self.faults.garbled_reads > 0:
                    self.faults.garbled_reads -= 1
                    return self.rng.integers(0, 65536, count).astype(np.uint16)
                return self.ram[register - RAM:register - RAM + count].copy()
            return np.zeros(count, np.uint16)

    # --- measuring -----------------------------------------------------------------------------
    def _measure(self) -> None:
        """Write the subpages measured since the last look into RAM (the newest wins)."""
        rate = REFRESH_HZ[(self.control >> 7) & 0x7]
        due = int((time.monotonic() - self.started) * rate)
        if due <= self.measured or self.faults.stalled:
            return
        self.measured = due
        subpage = due % 2
        self._write_subpage(subpage)
        self.status = (self.status & ~0x0007) | NEW_DATA | subpage
        self.subpages_served += 1

    def _write_subpage(self, subpage: int) -> None:
        """The counts that give the scene's temperatures back through calibration (the closed form
        for this unit's parameters: To = (ir / alpha + TaTr) ** 0.25 - ZERO_CELSIUS_K)."""
        from drivers.mlx90640.calibration import CHESS as CHESS_PATTERN
        from drivers.mlx90640.calibration import EMISSIVITY, IL, OPENAIR_TA_SHIFT, SCALEALPHA

        cal, ta, vdd = self.cal, AMBIENT_C, 3.3
        scene = np.asarray(self.scene_c(), float).reshape(-1) + self.rng.normal(0, NOISE_K, PIXELS)
        tr4, ta4 = (ta - OPENAIR_TA_SHIFT + ZERO_CELSIUS_K) ** 4, (ta + ZERO_CELSIUS_K) ** 4
        ta_tr = tr4 - (tr4 - ta4) / EMISSIVITY
        alpha = SCALEALPHA * 2.0 ** cal.alpha_scale / cal.alpha
        ir = alpha * ((scene + ZERO_CELSIUS_K) ** 4 - ta_tr) * EMISSIVITY
        drift = (1 + cal.kta / 2.0 ** cal.kta_scale * (ta - 25)) * (1 + cal.kv / 2.0 ** cal.kv_scale * (vdd - 3.3))
        raw = ir + cal.offset * drift
        pattern = CHESS_PATTERN if self.control & CHESS else IL
        mine = pattern == subpage
        words = np.round(raw).astype(np.int64) & 0xFFFF  # gain 1: the gain word is the EEPROM's
        self.ram[:PIXELS][mine] = words[mine]
        self.ram[778] = int(cal.gain_ee) & 0xFFFF
        self.ram[810] = int(round(cal.vdd25 / (2.0 ** cal.resolution_ee / 2.0 ** ((self.control & 0x0C00) >> 10)))) & 0xFFFF
        # PTAT and VBE for the ambient: ptat_art = ptat / (ptat * alpha_ptat + vbe) * 2**18
        ptat = 1700
        ptat_art = cal.v_ptat25 + cal.kt_ptat * (ta - 25)
        self.ram[800], self.ram[768] = ptat, int(round(ptat * 2 ** 18 / ptat_art - ptat * cal.alpha_ptat)) & 0xFFFF

    # --- the test's hands ----------------------------------------------------------------------
    def unplug(self) -> None:
        self.faults.unplugged = True

    def replug(self) -> None:
        self.faults.unplugged = False
        with self.lock:
            self.control, self.status = DEFAULT_CONTROL, 0  # a power cycle: the factory setting again
            self.started, self.measured = time.monotonic(), 0


def uniform_scene(celsius: float) -> Callable[[], np.ndarray]:
    return lambda: np.full((SIZE[1], SIZE[0]), celsius, np.float32)
