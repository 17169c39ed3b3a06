"""What an emulated thermal camera sees: the simulated scene's temperatures now (°C), through the
simulator's thermal camera, at the emulated camera's own resolution (the same field of view)."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


def scene_celsius(cfg: FusewatchConfig, size: tuple[int, int]) -> Callable[[], np.ndarray]:
    """A function giving the scene's °C now, float32 [h, w] for SIZE = (w, h), on the run's clock."""
    from drivers.sim.frames import make_cache, thermal_frame, thermal_message
    from drivers.sim.render import thermal_view
    from drivers.sim.scene import build_scene, scene_epoch_ns

    scene = build_scene(cfg.sim)
    cache = make_cache(thermal_view(), scene, color=False, temp=True)
    epoch = scene_epoch_ns(cfg.sim)
    count = itertools.count()

    def now_c() -> np.ndarray:
        counts, _ = thermal_frame(scene, cache, (time.time_ns() - epoch) / 1e9, next(count))
        celsius = thermal_message(counts).celsius()
        w, h = size
        return celsius if celsius.shape == (h, w) else cv2.resize(celsius, (w, h), interpolation=cv2.INTER_AREA)

    return now_c
