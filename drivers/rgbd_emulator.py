"""An emulated SDK RGB-D camera: what an OAK or an Orbbec driver's camera object hands the step,
made from the simulated scene, at the camera's rate, with the faults a USB camera shows (torn
frames, a stall, unplug and replug). ``detector`` stands in for a camera's on-device network:
here run on the host (an OAK runs its network on its own chip)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drivers.device import DeviceFault
from drivers.rgbd_sdk import WAIT_S, BadFrame, RgbdCapture
from drivers.sim import rig
from drivers.sim.rgbd_source import SimRgbdSource
from schemas.messages import Intrinsics


@dataclass
class RgbdFaults:
    stalled_until: float = 0.0  # enumerated, sending nothing
    unplugged: bool = False
    torn_frames: int = 0  # the next N frames are torn (counted and dropped by the step)


class EmulatedRgbd:
    def __init__(self, source: SimRgbdSource, rate_hz: float,
                 detector: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.source, self.period_s, self.detector = source, 1.0 / rate_hz, detector
        self.intrinsics: Intrinsics = rig.RGB_INTRINSICS
        self.faults = RgbdFaults()
        self.next_frame = time.monotonic()
        self.opens = 0

    def open(self) -> EmulatedRgbd:
        if self.faults.unplugged:
            raise DeviceFault("usb-unplugged", "no camera found (emulated: unplugged)")
        self.opens += 1
        return self

    def frames(self) -> RgbdCapture | None:
        if self.faults.unplugged:
            raise DeviceFault("usb-unplugged", "the camera is gone (emulated)")
        now = time.monotonic()
        if now < self.faults.stalled_until or self.next_frame - now > WAIT_S:
            time.sleep(WAIT_S)
            return None
        time.sleep(max(0.0, self.next_frame - now))
        self.next_frame = max(self.next_frame + self.period_s, time.monotonic())
        if self.faults.torn_frames > 0:
            self.faults.torn_frames -= 1
            raise BadFrame("short-frame", "a torn frame (emulated)")
        c = self.source.capture()
        boxes = self.detector(c.color) if self.detector is not None else None
        return RgbdCapture(c.color, c.depth_mm, boxes, lambda: self.source.truth(c))

    def close(self) -> None:
        pass
