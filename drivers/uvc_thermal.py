"""What the UVC thermal drivers share: the configuration (the camera's node, or its USB ids to find
it by), and a step that reads raw frames through a DeviceLink and publishes the camera's own
kelvin counts as ThermalFrame. Each camera says its frame size, how its counts are laid out in
the frame, and anything it must set up on opening (a Lepton's TLinear mode) or wait out (its
flat-field correction)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import ClassVar

import numpy as np
from pydantic import Field

from drivers.device import DeviceFault, DeviceLink
from drivers.uvc import UvcCamera, frame_problem, video_node
from schemas import ThermalFrame
from service.config.kinds import SensorSpec, absent_device
from service.runtime import Context, Emit, Step


class UvcThermal(SensorSpec):
    """A thermal camera that streams over UVC (``/dev/videoN``)."""

    product: ClassVar[str] = "UVC thermal camera"

    device: str | None = Field(None, description="its /dev/video node (default: the first camera with its USB ids)")
    serial: str | None = Field(None, description="USB serial number, when several such cameras are plugged in")
    emulate: bool = Field(False, description="an emulated camera that shows the simulated scene: no camera needed")

    @property
    def shows_sim_rig(self) -> bool:
        return self.emulate  # the emulated camera shows the simulator's thermal view at its own size

    def node(self) -> str:
        """The capture node to open now: the configured one, else the one with the camera's USB ids."""
        if self.device:
            return self.device
        for vid, pid in self.video_ids:
            found = video_node(vid, pid, self.serial)
            if found is not None:
                return found
        ids = ", ".join(f"{v:04x}:{p:04x}" for v, p in self.video_ids)
        raise DeviceFault("usb-unplugged", f"no {self.product} ({ids}) among the cameras; `fusewatch devices` lists "
                                           "what is plugged in")

    def absent(self) -> list[str]:
        if self.device and not self.emulate:
            found = absent_device(self.device, "device", self.name)
            return [found] if found else []
        return []


class UvcThermalStep(Step):
    """One frame a poll (the camera paces it); frames that are not the format's size are counted
    (``short-frame``) and dropped, and a camera that sends only those is reopened."""

    polls = True
    size: tuple[int, int] = (0, 0)  # the temperatures' (w, h)
    frame_bytes = 0  # the whole frame as the camera sends it
    kelvin_per_count = 0.01

    def __init__(self, spec: UvcThermal, open_camera: Callable[[], UvcCamera]) -> None:
        super().__init__()
        self.spec, self.open_camera = spec, open_camera
        self.key = spec.key
        self.outputs = spec.outputs()
        self.link: DeviceLink[UvcCamera] = DeviceLink(self, spec.name, "camera", self._open, lambda c: c.close())
        self.info.update(images=0)

    def _open(self) -> UvcCamera:
        camera = self.open_camera()
        try:
            self.set_up(camera)
        except DeviceFault:
            camera.close()
            raise
        return camera

    def set_up(self, camera: UvcCamera) -> None:
        """Set the camera up once it is open (a fault here closes it and tries again later)."""

    def ready(self, camera: UvcCamera) -> bool:
        """Whether the frame just read shows the scene (False: dropped, as during a Lepton's FFC)."""
        return True

    def counts(self, raw: np.ndarray) -> np.ndarray:
        """The frame's temperatures as uint16 counts [h, w] (kelvin_per_count each)."""
        raise NotImplementedError

    def poll(self, ctx: Context) -> list[Emit]:
        got = self.link.read(lambda camera: camera.read())
        if got is None or got[1] is None:
            return []
        raw = got[1]
        stamp = time.time_ns()
        problem = frame_problem(raw, self.frame_bytes)
        if problem is not None:  # not data: a camera sending only these goes silent, and is reopened
            self.decode_errors["short-frame"] = self.decode_errors.get("short-frame", 0) + 1
            self.info["frame_problem"] = problem
            return []
        self.link.data()
        shows = self.link.read(self.ready)  # a fault in a status query closes it as a read fault does
        if shows is None or not shows[1]:
            return []
        self.info["images"] = int(self.info["images"]) + 1
        body = ThermalFrame.kelvin(self.counts(raw), self.kelvin_per_count)
        return [Emit(self.key, body, stamp, frame_id=self.spec.name)]

    def close(self) -> None:
        self.link.drop()
