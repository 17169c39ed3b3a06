"""An emulated InfiRay P2 Pro / Topdon TC001 as the driver reads it through V4L2: 256x384 YUYV
frames at 25 Hz of a scene of temperatures, the upper half a grey picture of it (the camera's
own, auto-ranged), the lower half the temperatures in 1/64 K, with noise of its NETD."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from drivers.infiray.protocol import KELVIN_PER_COUNT, RATE_HZ, SIZE
from drivers.uvc_emulator import EmulatedUvc
from schemas.messages import ZERO_CELSIUS_K

NETD_K = 0.04  # <40 mK, as sold


class InfirayEmulator(EmulatedUvc):
    def __init__(self, scene_c: Callable[[], np.ndarray], rate_hz: float = RATE_HZ, seed: int = 0) -> None:
        super().__init__(self._frame, rate_hz)
        self.scene_c = scene_c
        self.rng = np.random.default_rng(seed)

    def _frame(self) -> np.ndarray:
        celsius = self.scene_c().astype(np.float64)
        assert celsius.shape == (SIZE[1], SIZE[0])
        celsius = celsius + self.rng.normal(0.0, NETD_K, celsius.shape)
        counts = np.clip(np.round((celsius + ZERO_CELSIUS_K) / KELVIN_PER_COUNT), 0, 65535).astype("<u2")
        lo, hi = float(celsius.min()), float(celsius.max())
        grey = np.round(255 * (celsius - lo) / max(hi - lo, 1e-3)).astype(np.uint8)
        picture = np.empty((SIZE[1], SIZE[0], 2), np.uint8)  # YUYV: Y for each pixel, U and V between
        picture[:, :, 0], picture[:, :, 1] = grey, 128
        return np.concatenate([picture.reshape(-1), counts.reshape(-1).view(np.uint8)])
