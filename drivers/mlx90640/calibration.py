"""The MLX90640's EEPROM calibration, and a subpage's temperatures from it.

The EEPROM's parameters are extracted by Adafruit's CircuitPython library (the kept one that
follows the datasheet, section 11); the temperatures are then computed here, vectorised over
the 768 pixels, by the same equations the library applies pixel by pixel in Python
(tests/test_mlx90640.py checks the two agree to the last bit). Why not the library's loop: its
frame read waits for the sensor with no time limit (a stalled sensor hangs it), a garbled read
raises from math.sqrt where this gives NaN for the driver to count, and this is 7x faster
(0.13 against 0.95 ms a subpage here).

Only this module imports the library (the optional extra ``[mlx90640]``), and only when a
sensor is opened: the driver registry imports every driver module, with or without the extra.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.i2c_bus import I2CBus
from drivers.mlx90640.protocol import PIXELS, signed
from schemas.messages import ZERO_CELSIUS_K

EMISSIVITY = 0.95  # skin and clothing (the library's default as well)
# The datasheet's constants, as the library has them: alpha's scale, and the reflected
# temperature in open air, this much under the sensor's own.
SCALEALPHA = 0.000001
OPENAIR_TA_SHIFT = 8.0


@functools.cache
def _extraction_class() -> Any:
    from drivers.mlx90640.driver import INSTALL
    from drivers.optional import load

    library = load("adafruit_mlx90640", "mlx90640", INSTALL)

    class Extraction(library.MLX90640):  # type: ignore[misc, name-defined]
        """The library's EEPROM extraction with its lists on the instance: it keeps them on the
        class, so reopening a sensor would add its faulty pixels again (and fail at five)."""

        def __init__(self, bus: I2CBus, address: int) -> None:
            self.brokenPixels: list[int] = []
            self.outlierPixels: list[int] = []
            self.alpha, self.offset, self.kta, self.kv = ([0] * PIXELS for _ in range(4))
            self.ksTo, self.ct = [0.0] * 5, [0.0] * 5
            self.cpAlpha, self.cpOffset, self.ilChessC = [0.0, 0.0], [0.0, 0.0], [0.0] * 3
            super().__init__(bus, address)

    assert library.SCALEALPHA == SCALEALPHA and library.OPENAIR_TA_SHIFT == OPENAIR_TA_SHIFT
    return Extraction


def library_extraction(bus: I2CBus, address: int) -> Any:
    """Adafruit's MLX90640 object on BUS: its EEPROM read and its parameters extracted."""
    return _extraction_class()(bus, address)


@dataclass(frozen=True)
class Calibration:
    """The EEPROM's parameters as numpy arrays (names as the datasheet's)."""

    k_vdd: float
    vdd25: float
    kv_ptat: float
    kt_ptat: float
    v_ptat25: float
    alpha_ptat: float
    gain_ee: float
    tgc: float
    ks_ta: float
    resolution_ee: int
    calibration_mode_ee: int
    ks_to: np.ndarray  # [4]
    ct: np.ndarray  # [4] °C: the corner temperatures of the four ranges
    alpha: np.ndarray  # [768] sensitivity, scaled by 2**alpha_scale / SCALEALPHA
    alpha_scale: int
    offset: np.ndarray
    kta: np.ndarray  # scaled by 2**kta_scale
    kta_scale: int
    kv: np.ndarray  # scaled by 2**kv_scale
    kv_scale: int
    cp_offset: np.ndarray  # [2] the compensation pixel's offsets, per subpage
    cp_kta: float
    cp_kv: float
    il_chess: np.ndarray  # [3]
    bad: np.ndarray  # [768] bool: broken or outlier pixels, filled by the driver


def read_calibration(bus: I2CBus, address: int) -> Calibration:
    """Read the EEPROM over BUS and extract its parameters (raises what the bus raises, or
    RuntimeError for an EEPROM the library rejects: more than four faulty pixels, adjacent ones)."""
    p = library_extraction(bus, address)
    bad = np.zeros(PIXELS, bool)
    bad[list(p.brokenPixels) + list(p.outlierPixels)] = True
    return Calibration(
        k_vdd=float(p.kVdd), vdd25=float(p.vdd25), kv_ptat=float(p.KvPTAT), kt_ptat=float(p.KtPTAT),
        v_ptat25=float(p.vPTAT25), alpha_ptat=float(p.alphaPTAT), gain_ee=float(p.gainEE), tgc=float(p.tgc),
        ks_ta=float(p.KsTa), resolution_ee=int(p.resolutionEE), calibration_mode_ee=int(p.calibrationModeEE),
        ks_to=np.array(p.ksTo[:4], float), ct=np.array(p.ct[:4], float),
        alpha=np.array(p.alpha, float), alpha_scale=int(p.alphaScale), offset=np.array(p.offset, float),
        kta=np.array(p.kta, float), kta_scale=int(p.ktaScale), kv=np.array(p.kv, float), kv_scale=int(p.kvScale),
        cp_offset=np.array(p.cpOffset, float), cp_kta=float(p.cpKta), cp_kv=float(p.cpKv),
        il_chess=np.array(p.ilChessC, float), bad=bad)


def supply_v(ram: np.ndarray, control: int, cal: Calibration) -> float:
    """Vdd from the RAM's word 810, at the ADC resolution the control register sets."""
    resolution_ram = (control & 0x0C00) >> 10
    correction = 2.0 ** cal.resolution_ee / 2.0 ** resolution_ram
    return float((correction * signed(ram[810]) - cal.vdd25) / cal.k_vdd + 3.3)


def ambient_c(ram: np.ndarray, vdd: float, cal: Calibration) -> float:
    """The sensor's own temperature (°C) from PTAT (word 800) and VBE (word 768)."""
    ptat, vbe = float(signed(ram[800])), float(signed(ram[768]))
    ptat_art = ptat / (ptat * cal.alpha_ptat + vbe) * 2.0 ** 18
    return (ptat_art / (1 + cal.kv_ptat * (vdd - 3.3)) - cal.v_ptat25) / cal.kt_ptat + 25


def patterns() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel: the interleaved pattern (row parity), the chess pattern, and the conversion pattern."""
    p = np.arange(PIXELS)
    il = p // 32 - (p // 64) * 2
    chess = il ^ (p % 2)
    conversion = ((p + 2) // 4 - (p + 3) // 4 + (p + 1) // 4 - p // 4) * (1 - 2 * il)
    return il, chess, conversion


IL, CHESS, CONVERSION = patterns()


def subpage_celsius(ram: np.ndarray, control: int, subpage: int, cal: Calibration,
                    emissivity: float = EMISSIVITY) -> tuple[np.ndarray, float]:
    """One subpage's object temperatures, [768] °C (NaN for the other subpage's pixels, bad
    pixels, and any the equations give no real answer for), and the sensor's ambient °C."""
    vdd = supply_v(ram, control, cal)
    ta = ambient_c(ram, vdd, cal)
    tr = ta - OPENAIR_TA_SHIFT  # the reflected temperature: in open air, about 8 °C under the sensor's own
    ta4, tr4 = (ta + ZERO_CELSIUS_K) ** 4, (tr + ZERO_CELSIUS_K) ** 4
    ta_tr = tr4 - (tr4 - ta4) / emissivity
    gain = cal.gain_ee / float(signed(ram[778]))
    mode = (control & 0x1000) >> 5
    cp = signed(ram[[776, 808]]).astype(float) * gain
    drift_cp = (1 + cal.cp_kta * (ta - 25)) * (1 + cal.cp_kv * (vdd - 3.3))
    cp[0] -= cal.cp_offset[0] * drift_cp
    cp[1] -= (cal.cp_offset[1] + (0.0 if mode == cal.calibration_mode_ee else cal.il_chess[0])) * drift_cp

    ir = signed(ram[:PIXELS]).astype(float) * gain
    ir -= cal.offset * (1 + cal.kta / 2.0 ** cal.kta_scale * (ta - 25)) * (1 + cal.kv / 2.0 ** cal.kv_scale * (vdd - 3.3))
    if mode != cal.calibration_mode_ee:
        ir += cal.il_chess[2] * (2 * IL - 1) - cal.il_chess[1] * CONVERSION
    ir = (ir - cal.tgc * cp[subpage]) / emissivity

    alpha = SCALEALPHA * 2.0 ** cal.alpha_scale / cal.alpha * (1 + cal.ks_ta * (ta - 25))
    k, ct = cal.ks_to, cal.ct
    with np.errstate(invalid="ignore", divide="ignore"):
        sx = k[1] * np.sqrt(np.sqrt(alpha ** 3 * (ir + alpha * ta_tr)))
        to = np.sqrt(np.sqrt(ir / (alpha * (1 - k[1] * ZERO_CELSIUS_K) + sx) + ta_tr)) - ZERO_CELSIUS_K
        band = np.select([to < ct[1], to < ct[2], to < ct[3]], [0, 1, 2], 3)
        corr_2 = 1 + k[1] * ct[2]
        corr = np.array([1 / (1 + k[0] * 40), 1.0, corr_2, corr_2 * (1 + k[2] * (ct[3] - ct[2]))])
        to = np.sqrt(np.sqrt(ir / (alpha * corr[band] * (1 + k[band] * (to - ct[band]))) + ta_tr)) - ZERO_CELSIUS_K
    measured = (CHESS if mode else IL) == subpage
    return np.where(measured & ~cal.bad, to, np.nan), ta
