"""An Orbbec camera through pyorbbecsdk (Orbbec SDK v2): colour and depth streams at the
configured size and rate, frames synchronised by the SDK and depth aligned to the colour by its
AlignFilter, intrinsics from the camera's parameters."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from drivers.device import DeviceFault
from drivers.orbbec.convert import color_bgr, depth_mm
from drivers.rgbd_sdk import WAIT_S, BadFrame, RgbdCapture
from schemas.messages import Intrinsics

if TYPE_CHECKING:
    from drivers.orbbec.driver import Orbbec


class OrbbecCamera:
    def __init__(self, ob: Any, spec: Orbbec) -> None:
        self.ob = ob
        try:
            if spec.serial:
                device = ob.Context().query_devices().get_device_by_serial_number(spec.serial)
                self.pipeline = ob.Pipeline(device)
            else:
                self.pipeline = ob.Pipeline()
        except RuntimeError as exc:  # "No device found"
            raise DeviceFault("usb-unplugged", f"Orbbec: {exc}") from None
        try:
            config = ob.Config()
            config.enable_stream(self._profile(ob.OBSensorType.COLOR_SENSOR, spec, ob.OBFormat.RGB))
            config.enable_stream(self._profile(ob.OBSensorType.DEPTH_SENSOR, spec, ob.OBFormat.Y16))
            self.pipeline.enable_frame_sync()
            self.pipeline.start(config)
            k = self.pipeline.get_camera_param().rgb_intrinsic
            self.intrinsics = Intrinsics(fx=float(k.fx), fy=float(k.fy), cx=float(k.cx), cy=float(k.cy))
        except RuntimeError as exc:
            self.close()
            raise DeviceFault("open-failed", f"Orbbec: {exc}") from None
        self.align = ob.AlignFilter(align_to_stream=ob.OBStreamType.COLOR_STREAM)

    def _profile(self, sensor: Any, spec: Orbbec, fmt: Any) -> Any:
        profiles = self.pipeline.get_stream_profile_list(sensor)
        try:
            return profiles.get_video_stream_profile(spec.width, spec.height, fmt, int(spec.rate_hz))
        except RuntimeError:  # not offered at that size: the camera's default, aligned to the colour anyway
            return profiles.get_default_video_stream_profile()

    def frames(self) -> RgbdCapture | None:
        try:
            frames = self.pipeline.wait_for_frames(int(WAIT_S * 1000))
            if frames is None:
                return None
            aligned = self.align.process(frames)
            if aligned is None:
                return None
            pair = aligned.as_frame_set()
            color, depth = pair.get_color_frame(), pair.get_depth_frame()
        except RuntimeError as exc:
            raise DeviceFault("usb-unplugged", f"Orbbec: {exc}") from None
        if color is None or depth is None:
            return None
        bgr = color_bgr(color.get_data(), color.get_format().name, color.get_width(), color.get_height())
        mm = depth_mm(depth.get_data(), depth.get_width(), depth.get_height(), float(depth.get_depth_scale()))
        if bgr is None or mm is None or bgr.shape[:2] != mm.shape:
            raise BadFrame("short-frame", f"Orbbec: a {color.get_format().name} frame that is not its size, or a format "
                                          "not handled")
        return RgbdCapture(bgr, mm)

    def close(self) -> None:
        try:
            self.pipeline.stop()
        except (RuntimeError, AttributeError):
            pass
