"""Microsoft Kinect v1 through the libfreenect Python binding (a system package): colour and
depth, raw 11-bit with its model, or registered to colour in mm."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from pydantic import Field

from drivers.device import DeviceFault, DeviceLink
from drivers.kinect.convert import kinect_frame
from drivers.optional import load, missing
from schemas.messages import KinectDepthModel
from service.config.kinds import SensorSpec, UsbIds, driver
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

INSTALL = ("install libfreenect's binding: `sudo apt install python3-freenect` and make the venv with "
           "--system-site-packages (or build OpenKinect/libfreenect wrappers/python)")


@driver(sensor="rgbd")
class Kinect(SensorSpec):
    """A Kinect v1 (Xbox 360) on USB through libfreenect."""

    # the camera; libfreenect also opens the motor and audio parts of the same Kinect
    usb_ids: ClassVar[UsbIds] = {(0x045E, 0x02AE): {}, (0x045E, 0x02B0): {"part": "motor"}, (0x045E, 0x02AD): {"part": "audio"}}

    kind: Literal["kinect"] = "kinect"
    index: int = Field(0, ge=0, description="which Kinect, when several are plugged in")
    depth: Literal["raw", "registered"] = Field("raw", description="raw: 11-bit values and their model (the paper's); "
                                                                   "registered: mm aligned to colour by libfreenect")
    model: KinectDepthModel = Field(default_factory=KinectDepthModel, description="this unit's raw depth to metres")

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return KinectStep(self)

    def problems(self) -> list[str]:
        return missing("freenect", self.name, self.kind, INSTALL)


class KinectStep(Step):
    polls = True

    def __init__(self, spec: Kinect) -> None:
        super().__init__()
        self.spec = spec
        self.freenect: Any = load("freenect", spec.kind, INSTALL)
        self.key = spec.key
        self.outputs = spec.outputs()
        self.link: DeviceLink[int] = DeviceLink(self, spec.name, "camera", lambda: spec.index, self._stop)

    def _stop(self, _index: int) -> None:
        self.freenect.sync_stop()

    def poll(self, ctx: Context) -> list[Emit]:
        index = self.link.get()
        if index is None:
            return []
        fmt = self.freenect.DEPTH_REGISTERED if self.spec.depth == "registered" else self.freenect.DEPTH_11BIT
        video = self.freenect.sync_get_video(index)
        depth = self.freenect.sync_get_depth(index, format=fmt)
        stamp = time.time_ns()
        if video is None or depth is None:  # libfreenect's sync API says "no device" this way
            self.link.fault(DeviceFault("usb-unplugged", f"no Kinect at index {index}"))
            return []
        self.link.data()
        frame = kinect_frame(video[0], depth[0], self.spec.depth == "registered", self.spec.model)
        return [Emit(self.key, frame, stamp, frame_id=self.spec.name)]

    def close(self) -> None:
        self.link.drop()
