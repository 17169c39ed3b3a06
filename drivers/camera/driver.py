"""Colour cameras through OpenCV: a UVC device (/dev/videoN), an RTSP or HTTP (MJPEG) stream (an IP
camera), or a video file; published as RGBDFrame with no depth."""

from __future__ import annotations

import math
import re
import time
from typing import TYPE_CHECKING, Literal

import cv2
import numpy as np
from pydantic import Field

from drivers.device import DeviceFault, DeviceLink
from schemas import RGBDFrame
from schemas.messages import Intrinsics
from service.config.kinds import SensorSpec, absent_device, driver, missing_file
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

OPEN_TIMEOUT_MS = 3000
READ_TIMEOUT_MS = 1000  # a stream that sends nothing for this long is a fault, not a hang
STREAM = re.compile(r"^(rtsp|rtsps|http|https)://")


@driver(sensor="rgbd")
class ColorCamera(SensorSpec):
    """A colour camera with no depth: UVC device, RTSP/HTTP stream or video file."""

    kind: Literal["camera"] = "camera"
    source: str = Field(description="/dev/video0, rtsp://..., http://host/video.mjpg, or a video file")
    width: int | None = Field(None, gt=0, description="capture size to ask a UVC camera for")
    height: int | None = Field(None, gt=0)
    rate_hz: float | None = Field(None, gt=0, le=120, description="a file's playback rate (default: its own); "
                                                                  "a UVC camera's requested rate")
    loop: bool = Field(False, description="a file: play again from the start at its end")
    hfov_deg: float = Field(60.0, gt=1, lt=179, description="horizontal field of view, for intrinsics when none are given")
    fx: float | None = Field(None, gt=0, description="intrinsics (pixels); from hfov_deg when absent")
    fy: float | None = Field(None, gt=0)
    cx: float | None = None
    cy: float | None = None

    @property
    def kind_of_source(self) -> Literal["device", "stream", "file"]:
        if STREAM.match(self.source):
            return "stream"
        if self.source.startswith("/dev/") or self.source.isdigit():
            return "device"
        return "file"

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return CameraStep(self)

    def problems(self) -> list[str]:
        if self.kind_of_source == "file":
            found = missing_file(self.source, "source", self.name)
            return [found] if found else []
        return []  # a camera or stream that is not there yet is waited for

    def absent(self) -> list[str]:
        if self.kind_of_source == "device" and self.source.startswith("/dev/"):
            found = absent_device(self.source, "source", self.name)
            return [found] if found else []
        return []

    def intrinsics(self, width: int, height: int) -> Intrinsics:
        f = (width / 2) / math.tan(math.radians(self.hfov_deg) / 2)
        return Intrinsics(fx=self.fx or f, fy=self.fy or self.fx or f,
                          cx=self.cx if self.cx is not None else (width - 1) / 2,
                          cy=self.cy if self.cy is not None else (height - 1) / 2)


def open_capture(spec: ColorCamera) -> cv2.VideoCapture:
    kind = spec.kind_of_source
    params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, OPEN_TIMEOUT_MS, cv2.CAP_PROP_READ_TIMEOUT_MSEC, READ_TIMEOUT_MS]
    if kind == "device":
        index = int(spec.source) if spec.source.isdigit() else spec.source
        cap = cv2.VideoCapture(index, cv2.CAP_V4L2)
        for prop, value in ((cv2.CAP_PROP_FRAME_WIDTH, spec.width), (cv2.CAP_PROP_FRAME_HEIGHT, spec.height),
                            (cv2.CAP_PROP_FPS, spec.rate_hz)):
            if value:
                cap.set(prop, float(value))
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # the newest frame, not a queue of old ones
    else:
        cap = cv2.VideoCapture(spec.source, cv2.CAP_FFMPEG, params)
    if not cap.isOpened():
        cap.release()
        what = {"device": "no such camera (or it is busy)", "stream": "the stream does not answer",
                "file": "not a video OpenCV can read"}[kind]
        raise DeviceFault("open-failed", f"{spec.source}: {what}")
    return cap


class CameraStep(Step):
    """One frame a poll: a live camera or stream paces itself; a file is paced at its rate."""

    polls = True

    def __init__(self, spec: ColorCamera) -> None:
        super().__init__()
        self.spec = spec
        self.key = spec.key
        self.outputs = spec.outputs()
        self.file = spec.kind_of_source == "file"
        self.link: DeviceLink[cv2.VideoCapture] = DeviceLink(self, spec.name, "camera", self._open, lambda c: c.release())
        self.period_s = 0.0
        self.next_due = 0.0
        self.intrinsics: Intrinsics | None = None
        self.size = (0, 0)
        self.info.update(frames=0)

    def _open(self) -> cv2.VideoCapture:
        cap = open_capture(self.spec)
        fps = cap.get(cv2.CAP_PROP_FPS)
        rate = self.spec.rate_hz or (fps if 0 < fps < 240 else 30.0)
        self.period_s = 1.0 / rate if self.file else 0.0
        self.next_due = time.monotonic()
        self.info["source_fps"] = round(float(fps), 2)
        return cap

    def poll(self, ctx: Context) -> list[Emit]:
        cap = self.link.get()
        if cap is None:
            return []
        if self.period_s:
            wait = self.next_due - time.monotonic()
            if wait > 0:
                time.sleep(min(wait, 0.1))
                return []
            self.next_due = max(self.next_due + self.period_s, time.monotonic() - self.period_s)
        ok, image = cap.read()
        stamp = time.time_ns()
        if not ok or image is None:
            if self.file and not self.spec.loop:
                self.done = True  # played out: the process ends, as a finished recording does
                return []
            if self.file:
                cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                return []
            self.link.fault(DeviceFault("no-frame", f"{self.spec.source}: no frame"))
            return []
        self.link.data()
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        h, w = image.shape[:2]
        if self.intrinsics is None or self.size != (w, h):
            self.intrinsics, self.size = self.spec.intrinsics(w, h), (w, h)
        self.info["frames"] = int(self.info["frames"]) + 1
        frame = RGBDFrame(color=np.ascontiguousarray(image), intrinsics=self.intrinsics)
        return [Emit(self.key, frame, stamp, frame_id=self.spec.name)]

    def close(self) -> None:
        self.link.drop()
