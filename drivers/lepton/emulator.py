"""An emulated Lepton on a PureThermal board, as the driver reads it through V4L2: Y16 frames of
a scene of temperatures at the Lepton's rate, and the SDK's controls on their extension units.

As the camera does: TLinear off until the driver turns it on (frames are then uncalibrated
14-bit counts), kelvin at the resolution set once it is on; a flat-field correction every
``ffc_every_s`` during which the status is BUSY and the frame is frozen; noise of its NETD.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from drivers.lepton.protocol import (
    KELVIN_PER_COUNT,
    RAD_TLINEAR_ENABLE,
    RAD_TLINEAR_RESOLUTION,
    RATE_HZ,
    SYS_FFC_STATUS,
    FfcStatus,
    Model,
    pack,
    unpack,
)
from drivers.uvc_emulator import EmulatedUvc
from schemas.messages import ZERO_CELSIUS_K

NETD_K = 0.05  # the Lepton 3.5's thermal sensitivity (<50 mK)
FFC_S = 0.4  # how long the shutter stays closed


class LeptonEmulator(EmulatedUvc):
    def __init__(self, model: Model, scene_c: Callable[[], np.ndarray], rate_hz: float = RATE_HZ,
                 ffc_every_s: float = 180.0, tlinear: bool = False, seed: int = 0) -> None:
        super().__init__(self._frame, rate_hz)
        self.model, self.scene_c = model, scene_c
        self.ffc_every_s = ffc_every_s
        self.rng = np.random.default_rng(seed)
        self.started = time.monotonic()
        self.last: np.ndarray | None = None
        self.controls = {(c.unit, c.selector): pack(v) for c, v in (
            (SYS_FFC_STATUS, FfcStatus.READY), (RAD_TLINEAR_ENABLE, int(tlinear)), (RAD_TLINEAR_RESOLUTION, 1))}

    def in_ffc(self) -> bool:
        return (time.monotonic() - self.started) % self.ffc_every_s > self.ffc_every_s - FFC_S

    def get_control(self, unit: int, selector: int, size: int) -> bytes:
        if (unit, selector) == (SYS_FFC_STATUS.unit, SYS_FFC_STATUS.selector):
            self.controls[(unit, selector)] = pack(FfcStatus.BUSY if self.in_ffc() else FfcStatus.READY)
        return super().get_control(unit, selector, size)

    def _control(self, command_unit: int, command_selector: int) -> int:
        value = self.controls.get((command_unit, command_selector))
        return unpack(value) if value is not None else 0  # a Lepton without the control: as if off

    def _frame(self) -> np.ndarray:
        if self.in_ffc() and self.last is not None:
            return self.last  # the shutter is closed: the camera repeats its last frame
        celsius = self.scene_c().astype(np.float64)
        celsius = celsius + self.rng.normal(0.0, NETD_K, celsius.shape)
        if self._control(RAD_TLINEAR_ENABLE.unit, RAD_TLINEAR_ENABLE.selector):
            per = KELVIN_PER_COUNT[self._control(RAD_TLINEAR_RESOLUTION.unit, RAD_TLINEAR_RESOLUTION.selector)]
            counts = (celsius + ZERO_CELSIUS_K) / per
        else:
            counts = 8192 + (celsius - 25.0) * 30.0  # raw 14-bit counts: no temperature in them
        frame = np.clip(np.round(counts), 0, 65535).astype("<u2")
        self.last = frame.reshape(-1).view(np.uint8).copy()
        return self.last
