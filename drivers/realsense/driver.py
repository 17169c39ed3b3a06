"""Intel RealSense (D4xx) through pyrealsense2 (the optional extra ``[realsense]``): colour and
depth aligned to it, intrinsics from the device."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from drivers.device import DeviceFault, DeviceLink
from drivers.optional import load, missing
from drivers.realsense.convert import realsense_frame
from schemas.messages import Intrinsics
from service.config.kinds import SensorSpec, UsbIds, driver
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

INSTALL = ("pip install 'fusewatch[realsense]' (pyrealsense2 has aarch64 wheels for Python 3.9, 3.10 and 3.12 only; "
           "elsewhere build librealsense with its Python binding)")
WAIT_MS = 100  # a poll returns within this even when the camera sends nothing


@driver(sensor="rgbd")
class RealSense(SensorSpec):
    """An Intel RealSense D4xx on USB 3."""

    # D415, D435, D435i, D455, D405, D456 (librealsense's rs_usb ids)
    usb_ids: ClassVar[UsbIds] = {(0x8086, pid): {} for pid in (0x0AD3, 0x0B07, 0x0B3A, 0x0B5C, 0x0B5B, 0x0B6B)}

    kind: Literal["realsense"] = "realsense"
    serial: str | None = Field(None, description="the camera's serial number, when several are plugged in")
    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)
    rate_hz: Literal[6, 15, 30, 60] = 30

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return RealSenseStep(self)

    def problems(self) -> list[str]:
        return missing("pyrealsense2", self.name, self.kind, INSTALL)


class RealSenseCamera:
    def __init__(self, rs: Any, spec: RealSense) -> None:
        self.rs = rs
        config = rs.config()
        if spec.serial:
            config.enable_device(spec.serial)
        config.enable_stream(rs.stream.depth, spec.width, spec.height, rs.format.z16, spec.rate_hz)
        config.enable_stream(rs.stream.color, spec.width, spec.height, rs.format.bgr8, spec.rate_hz)
        self.pipeline = rs.pipeline()
        try:
            profile = self.pipeline.start(config)
        except RuntimeError as exc:  # no device, or the stream mode is not offered
            raise DeviceFault("usb-unplugged", f"RealSense: {exc}") from None
        self.depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        k = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        self.intrinsics = Intrinsics(fx=k.fx, fy=k.fy, cx=k.ppx, cy=k.ppy)
        self.align = rs.align(rs.stream.color)

    def frames(self) -> tuple[np.ndarray, np.ndarray] | None:
        try:
            ok, frames = self.pipeline.try_wait_for_frames(WAIT_MS)
        except RuntimeError as exc:
            raise DeviceFault("usb-unplugged", f"RealSense: {exc}") from None
        if not ok:
            return None
        aligned = self.align.process(frames)
        depth, color = aligned.get_depth_frame(), aligned.get_color_frame()
        if not depth or not color:
            return None
        return np.asanyarray(color.get_data()), np.asanyarray(depth.get_data())

    def close(self) -> None:
        try:
            self.pipeline.stop()
        except RuntimeError:
            pass


class RealSenseStep(Step):
    polls = True

    def __init__(self, spec: RealSense) -> None:
        super().__init__()
        self.spec = spec
        rs = load("pyrealsense2", spec.kind, INSTALL)
        self.key = spec.key
        self.outputs = spec.outputs()
        self.link: DeviceLink[RealSenseCamera] = DeviceLink(self, spec.name, "camera", lambda: RealSenseCamera(rs, spec),
                                                            RealSenseCamera.close)

    def poll(self, ctx: Context) -> list[Emit]:
        got = self.link.read(RealSenseCamera.frames)
        if got is None or got[1] is None:
            return []
        camera, (color, depth) = got[0], got[1]
        stamp = time.time_ns()
        self.link.data()
        frame = realsense_frame(color, depth, camera.depth_scale, camera.intrinsics)
        return [Emit(self.key, frame, stamp, frame_id=self.spec.name)]

    def close(self) -> None:
        self.link.drop()
