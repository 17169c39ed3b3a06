"""Melexis MLX90640 (32x24) on I2C: the EEPROM's calibration applied to each subpage, the two
chess-pattern subpages merged into one image, published as ThermalFrame in centikelvin.

The sensor measures half its pixels a subpage, alternating at the refresh rate; each published
frame is the newest subpage over the other one's last (so frames come at the refresh rate once
both have been seen). Its faulty pixels (at most four, named in the EEPROM) are filled from their
neighbours. A read that does not make sense (a garbled transfer: an ambient outside the sensor's
range, pixels with no real temperature) is counted ``bad-frame`` and dropped.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from pydantic import Field, field_validator

from drivers.device import DeviceFault, DeviceLink
from drivers.i2c_bus import I2CBus, LinuxI2C, close_bus, read_words, write_word
from drivers.mlx90640.protocol import (
    ADDRESS,
    CHESS,
    CLEAR_NEW_DATA,
    CONTROL,
    NEW_DATA,
    PIXELS,
    RAM,
    RAM_WORDS,
    REFRESH_HZ,
    SIZE,
    STATUS,
    with_refresh,
)
from drivers.optional import missing
from schemas import ThermalFrame
from schemas.messages import ZERO_CELSIUS_K
from service.config.kinds import SensorSpec, absent_device, driver
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from drivers.mlx90640.calibration import Calibration
    from service.config.models import FusewatchConfig

logger = logging.getLogger(__name__)

INSTALL = "pip install 'fusewatch[mlx90640]' (Adafruit's MLX90640 library and smbus2; pure Python)"
CENTIKELVIN = 0.01
AMBIENT_RANGE_C = (-40.0, 125.0)  # the sensor's operating range: an ambient outside it is a garbled read
MIN_VALID = 0.9  # share of a subpage's good pixels that must have a temperature


@driver(sensor="thermal")
class Mlx90640(SensorSpec):
    """A Melexis MLX90640 32x24 thermal array on I2C (the Pi header's bus 1)."""

    i2c_addresses: ClassVar[dict[int, dict[str, str]]] = {ADDRESS: {}}

    kind: Literal["mlx90640"] = "mlx90640"
    bus: int = Field(1, ge=0, description="the I2C bus: /dev/i2c-N (the Pi header's pins 3 and 5 are bus 1)")
    address: int = Field(ADDRESS, ge=0x08, le=0x77)
    rate_hz: float = Field(4.0, description="subpages a second, one of 0.5, 1, 2, 4, 8, 16, 32, 64 (the frame rate once "
                                            "both are seen); above 4 Hz the bus must run at 400 kHz or more "
                                            "(dtparam=i2c_arm_baudrate=400000)")
    emissivity: float = Field(0.95, gt=0.1, le=1.0, description="of what it looks at: people's skin and clothes")
    emulate: bool = Field(False, description="an emulated sensor that shows the simulated scene: no sensor needed")

    @field_validator("rate_hz")
    @classmethod
    def _a_refresh_rate(cls, v: float) -> float:
        if v not in REFRESH_HZ:
            raise ValueError(f"the sensor's refresh rates are {', '.join(f'{r:g}' for r in REFRESH_HZ)} Hz")
        return v

    @property
    def shows_sim_rig(self) -> bool:
        return self.emulate

    @property
    def image_size(self) -> tuple[int, int]:
        return SIZE

    def make_step(self, cfg: FusewatchConfig) -> Step:
        if self.emulate:
            from drivers.mlx90640.emulator import Mlx90640Emulator
            from drivers.sim.thermal_source import scene_celsius

            emulator = Mlx90640Emulator(scene_celsius(cfg, SIZE))
            return Mlx90640Step(self, lambda: emulator)
        return Mlx90640Step(self, lambda: LinuxI2C(self.bus))

    def problems(self) -> list[str]:
        return missing("adafruit_mlx90640", self.name, self.kind, INSTALL) + missing("smbus2", self.name, self.kind, INSTALL)

    def absent(self) -> list[str]:
        found = None if self.emulate else absent_device(f"/dev/i2c-{self.bus}", "bus", self.name)
        return [found] if found else []


@dataclass
class Sensor:
    bus: I2CBus
    cal: Calibration
    control: int


def _close(sensor: Sensor) -> None:
    close_bus(sensor.bus)


def fill_bad(image: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Each faulty pixel as the mean of its neighbours that have a temperature ([24, 32])."""
    out = image.copy()
    h, w = image.shape
    for r, c in zip(*np.nonzero(bad.reshape(h, w)), strict=True):  # at most four
        around = image[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2]
        out[r, c] = np.nanmean(around) if np.isfinite(around).any() else np.nan
    return out


class Mlx90640Step(Step):
    """One subpage a poll when the sensor has one (the status register says), merged and published."""

    polls = True

    def __init__(self, spec: Mlx90640, open_bus: Callable[[], I2CBus]) -> None:
        super().__init__()
        self.spec, self.open_bus = spec, open_bus
        self.key = spec.key
        self.outputs = spec.outputs()
        period = 1.0 / spec.rate_hz
        self.nap_s = min(0.05, period / 4)
        self.link: DeviceLink[Sensor] = DeviceLink(self, spec.name, "sensor", self._open, _close,
                                                   silent_after_s=max(1.0, 2.5 * period), reopen_after_s=max(3.0, 5 * period))
        self.image = np.full(PIXELS, np.nan)
        self.seen = [False, False]
        self.info.update(subpages=0, images=0)

    def _open(self) -> Sensor:
        bus = self.open_bus()
        try:
            sensor = self._set_up(bus)
        except Exception:  # any failure: the bus is closed before the link tries again
            close_bus(bus)
            raise
        self.image[:], self.seen = np.nan, [False, False]
        self.info.update(faulty_pixels=int(sensor.cal.bad.sum()), control=f"0x{sensor.control:04x}")
        return sensor

    def _set_up(self, bus: I2CBus) -> Sensor:
        from drivers.mlx90640.calibration import read_calibration

        try:
            cal = read_calibration(bus, self.spec.address)
        except ValueError as exc:  # adafruit_bus_device's probe: nothing at the address
            raise DeviceFault("sensor-unplugged", f"I2C bus {self.spec.bus}: {exc}") from None
        except RuntimeError as exc:  # the library rejects the EEPROM (too many faulty pixels)
            raise DeviceFault("bad-eeprom", f"the sensor's EEPROM: {exc}") from None
        control = with_refresh(int(read_words(bus, self.spec.address, CONTROL, 1)[0]), self.spec.rate_hz) | CHESS | 1
        write_word(bus, self.spec.address, CONTROL, control)
        write_word(bus, self.spec.address, STATUS, CLEAR_NEW_DATA)
        return Sensor(bus, cal, control)

    def _subpage(self, sensor: Sensor) -> tuple[int, np.ndarray] | None:
        address = self.spec.address
        status = int(read_words(sensor.bus, address, STATUS, 1)[0])
        if not status & NEW_DATA:
            time.sleep(self.nap_s)
            return None
        ram = read_words(sensor.bus, address, RAM, RAM_WORDS)
        write_word(sensor.bus, address, STATUS, CLEAR_NEW_DATA)
        return status & 1, ram

    def poll(self, ctx: Context) -> list[Emit]:
        from drivers.mlx90640.calibration import subpage_celsius

        got = self.link.read(self._subpage)
        if got is None or got[1] is None:
            return []
        sensor, (subpage, ram) = got[0], got[1]
        stamp = time.time_ns()
        self.link.data()
        t0 = time.perf_counter()
        to, ta = subpage_celsius(ram, sensor.control, subpage, sensor.cal, self.spec.emissivity)
        mine = np.isfinite(to)
        expected = PIXELS // 2 - int(sensor.cal.bad.sum())
        if not AMBIENT_RANGE_C[0] <= ta <= AMBIENT_RANGE_C[1] or mine.sum() < MIN_VALID * expected:
            self.decode_errors["bad-frame"] = self.decode_errors.get("bad-frame", 0) + 1
            return []
        self.image[mine] = to[mine]
        self.seen[subpage] = True
        self.info.update(subpages=int(self.info["subpages"]) + 1, ambient_c=round(ta, 2))
        if not all(self.seen):
            return []
        celsius = fill_bad(self.image.reshape(SIZE[1], SIZE[0]), sensor.cal.bad)
        ctx.observe("calibrate", time.perf_counter() - t0)
        counts = np.clip(np.round((np.nan_to_num(celsius, nan=-ZERO_CELSIUS_K) + ZERO_CELSIUS_K) / CENTIKELVIN), 0, 65535)
        self.info["images"] = int(self.info["images"]) + 1
        return [Emit(self.key, ThermalFrame.kelvin(counts.astype(np.uint16), CENTIKELVIN), stamp, frame_id=self.spec.name)]

    def close(self) -> None:
        self.link.drop()
