"""What the RGB-D drivers that run on a vendor's SDK share (an OAK through depthai, an Orbbec
through pyorbbecsdk): the configuration, the camera as the step reads it, and the step, which
publishes colour with depth aligned to it as RGBDFrame (and the boxes of the camera's own
detector, when it has one) through a DeviceLink.

An emulated camera (``emulate = true``) shows the simulated scene through the simulator's RGB-D
camera, and can publish the scene's truth for its frames (``publish_truth``), so a run with it in
place of the simulated camera is scored as that one is."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydantic import Field

from drivers.device import DeviceLink
from schemas import RGBDFrame, SimTruth
from schemas.messages import Intrinsics
from service import keys
from service.config.kinds import SensorSpec
from service.runtime import Context, Emit, Output, Step

WAIT_S = 0.1  # a poll returns within this even when the camera sends nothing


class BadFrame(Exception):
    """A frame that cannot be used (torn, or in a format not handled): counted by ``kind`` and
    dropped; the camera stays open."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


@dataclass
class RgbdCapture:
    color: np.ndarray  # BGR8 [H, W, 3]
    depth_mm: np.ndarray  # uint16 [H, W] aligned to the colour, 0 = no reading
    detections: np.ndarray | None = None  # float32 [N, 5] x, y, w, h, score: the camera's own detector
    truth: Callable[[], SimTruth] | None = None  # an emulated camera: the scene's truth for this frame


class RgbdCamera(Protocol):
    intrinsics: Intrinsics

    def frames(self) -> RgbdCapture | None:
        """The next aligned pair, or None when none came within about WAIT_S. Raises DeviceFault
        (the camera is gone or stuck) or BadFrame (this frame only)."""

    def close(self) -> None:
        """Stop it; never raises."""


class SdkRgbd(SensorSpec):
    """An RGB-D camera on a vendor SDK."""

    serial: str | None = Field(None, description="the camera's serial number, when several are plugged in")
    width: int = Field(640, gt=0, description="colour (and aligned depth) width")
    height: int = Field(480, gt=0)
    rate_hz: float = Field(30.0, gt=0, le=60)
    emulate: bool = Field(False, description="an emulated camera that shows the simulated scene: no camera or SDK needed")
    publish_truth: bool = Field(False, description="an emulated camera: publish sim/truth for its frames (scoring)")

    @property
    def emulates(self) -> str | None:
        return "sim_rgbd" if self.emulate else None

    @property
    def simulated_truth(self) -> bool:
        return self.emulate and self.publish_truth

    def outputs(self) -> tuple[Output, ...]:
        truth = (Output(keys.SIM_TRUTH, SimTruth),) if self.simulated_truth else ()
        return (*super().outputs(), *truth)


class SdkRgbdStep(Step):
    polls = True

    def __init__(self, spec: SdkRgbd, open_camera: Callable[[], RgbdCamera]) -> None:
        super().__init__()
        self.spec = spec
        self.key = spec.key
        self.outputs = spec.outputs()
        self.link: DeviceLink[RgbdCamera] = DeviceLink(self, spec.name, "camera", open_camera, lambda c: c.close())
        self.info.update(frames=0, detections=0)

    def _frames(self, camera: RgbdCamera) -> RgbdCapture | None:
        try:
            return camera.frames()
        except BadFrame as bad:
            self.decode_errors[bad.kind] = self.decode_errors.get(bad.kind, 0) + 1
            self.info["frame_problem"] = str(bad)
            return None

    def poll(self, ctx: Context) -> list[Emit]:
        got = self.link.read(self._frames)
        if got is None or got[1] is None:
            return []
        camera, cap = got[0], got[1]
        stamp = time.time_ns()
        self.link.data()
        frame = RGBDFrame(color=cap.color, depth=cap.depth_mm, intrinsics=camera.intrinsics, detections=cap.detections)
        self.info["frames"] = int(self.info["frames"]) + 1
        if cap.detections is not None:
            self.info["detections"] = int(self.info["detections"]) + len(cap.detections)
        out = [Emit(self.key, frame, stamp, frame_id=self.spec.name)]
        if cap.truth is not None and self.spec.simulated_truth and ctx.wanted(keys.SIM_TRUTH):
            out.append(Emit(keys.SIM_TRUTH, cap.truth(), stamp, frame_id=self.spec.name))
        return out

    def close(self) -> None:
        self.link.drop()
