"""What an emulated RGB-D camera sees: the simulated scene through the simulator's RGB-D camera
(colour, depth in mm, who is in each pixel), and the scene's truth for a frame, so a run with the
emulated camera in place of the simulated one is scored as the simulated one is."""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drivers.sim.frames import make_cache, person_ids, rgbd_frame, truth, unoccluded_pixels
from drivers.sim.render import View, rgb_view, thermal_view, tof_view
from drivers.sim.scene import Scene, build_scene, scene_epoch_ns
from schemas import SimTruth

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


@dataclass
class SimCapture:
    t_s: float  # scene time
    color: np.ndarray  # BGR8
    depth_mm: np.ndarray  # uint16, 0 = no reading
    ids: np.ndarray  # person id of each pixel


def scene_truth(scene: Scene, others: dict[str, View], cache_view_alone: dict[int, int], t: float,
                ids: np.ndarray) -> SimTruth:
    """The scene's truth at T for a frame of the RGB-D camera whose pixels show IDS."""
    states = scene.people(t)
    other = {name: person_ids(scene, view, states, t) for name, view in others.items()}
    return truth(scene, t, ids, other["thermal"], other["tof"], cache_view_alone)


class SimRgbdSource:
    def __init__(self, cfg: FusewatchConfig) -> None:
        self.scene = build_scene(cfg.sim)
        self.cache = make_cache(rgb_view(), self.scene, color=True, temp=False)
        self.views = {"thermal": thermal_view(), "tof": tof_view()}
        self.epoch = scene_epoch_ns(cfg.sim)
        self.count = itertools.count()

    def capture(self) -> SimCapture:
        t = (time.time_ns() - self.epoch) / 1e9
        color, depth, ids = rgbd_frame(self.scene, self.cache, t, next(self.count), "mm")
        return SimCapture(t, color, depth, ids)

    def truth(self, c: SimCapture) -> SimTruth:
        return scene_truth(self.scene, self.views, unoccluded_pixels(self.scene, self.cache, c.t_s), c.t_s, c.ids)
