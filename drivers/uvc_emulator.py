"""An emulated UVC camera: what V4l2Camera gives the driver (raw frame bytes at the camera's rate,
extension-unit controls), made from a scene of temperatures by the camera's own encoding.

Each thermal driver's emulator says how its camera encodes a frame and answers its controls;
this is the part they share: pacing, and the faults a USB camera shows (short frames, a stall
with the camera still enumerated, unplug and replug). Used by the tests and by a driver's
``emulate = true``: the simulated scene through the real driver, on a machine with no camera.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drivers.device import DeviceFault
from drivers.uvc import READ_TIMEOUT_MS


@dataclass
class UvcFaults:
    """Faults the emulated camera shows; tests set them while the driver runs."""

    short_frames: int = 0  # the next N frames lose their last 512 bytes
    stalled_until: float = 0.0  # reads time out until this monotonic time
    unplugged: bool = False


class EmulatedUvc:
    """One emulated camera: ``frame()`` makes its next frame's bytes; ``open()`` is what opening
    its /dev/video node does (the camera itself, or a fault when it is not plugged in)."""

    def __init__(self, frame: Callable[[], np.ndarray], rate_hz: float) -> None:
        self.frame = frame
        self.period_s = 1.0 / rate_hz
        self.faults = UvcFaults()
        self.controls: dict[tuple[int, int], bytes] = {}
        self.next_frame = time.monotonic()
        self.frames_served = 0
        self.opens = 0

    def open(self) -> EmulatedUvc:
        if self.faults.unplugged:
            raise DeviceFault("usb-unplugged", "no such camera (emulated: unplugged)")
        self.opens += 1
        return self

    def unplug(self) -> None:
        self.faults.unplugged = True

    def replug(self) -> None:
        self.faults.unplugged = False

    def read(self) -> np.ndarray | None:
        if self.faults.unplugged:
            raise DeviceFault("usb-unplugged", "the camera is gone (emulated)")
        now = time.monotonic()
        if now < self.faults.stalled_until:
            time.sleep(min(READ_TIMEOUT_MS / 1000, self.faults.stalled_until - now))
            raise DeviceFault("usb-timeout", f"no frame within {READ_TIMEOUT_MS} ms (emulated stall)")
        if self.next_frame > now:
            time.sleep(self.next_frame - now)
        self.next_frame = max(self.next_frame + self.period_s, time.monotonic())
        data = self.frame()
        self.frames_served += 1
        if self.faults.short_frames > 0:
            self.faults.short_frames -= 1
            return data[:-512]
        return data

    def get_control(self, unit: int, selector: int, size: int) -> bytes:
        self._check()
        value = self.controls.get((unit, selector))
        if value is None or len(value) != size:
            raise DeviceFault("control-failed", f"extension unit {unit} control {selector}: Broken pipe (emulated)")
        return value

    def set_control(self, unit: int, selector: int, data: bytes) -> None:
        self._check()
        if (unit, selector) not in self.controls:
            raise DeviceFault("control-failed", f"extension unit {unit} control {selector}: Broken pipe (emulated)")
        self.controls[(unit, selector)] = bytes(data)

    def _check(self) -> None:
        if self.faults.unplugged:
            raise DeviceFault("usb-unplugged", "the camera is gone (emulated)")

    def close(self) -> None:
        pass
