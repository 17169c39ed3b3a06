"""An OAK-D through depthai's v3 API: colour at the configured size, stereo depth aligned to it
on the device, synchronised on the device, and (with ``detector_model``) a detection network on
the device's own accelerator, fed the whole colour field stretched to the network's input (so its
normalised boxes map onto the colour frame). The network is an NN archive on disk: nothing is
downloaded (depthai's model zoo is not used)."""

from __future__ import annotations

import time
from datetime import timedelta
from typing import TYPE_CHECKING, Any

import numpy as np

from drivers.device import DeviceFault
from drivers.oak.convert import intrinsics_of, person_boxes
from drivers.rgbd_sdk import WAIT_S, RgbdCapture

if TYPE_CHECKING:
    from drivers.oak.driver import Oak

MONO_SIZE = (640, 400)  # the OAK-D's stereo pair at 400p


class OakCamera:
    def __init__(self, dai: Any, spec: Oak) -> None:
        self.dai, self.size = dai, (spec.width, spec.height)
        self.person_label = spec.person_label
        try:
            self.device = dai.Device(dai.DeviceInfo(spec.serial)) if spec.serial else dai.Device()
        except RuntimeError as exc:  # no device, or it is busy
            raise DeviceFault("usb-unplugged", f"OAK: {exc}") from None
        try:
            self.pipeline = self._build(spec)
            k = self.device.readCalibration().getCameraIntrinsics(dai.CameraBoardSocket.CAM_A, *self.size)
            self.intrinsics = intrinsics_of(k)
            self.pipeline.start()
        except RuntimeError as exc:
            self.close()
            raise DeviceFault("open-failed", f"OAK: {exc}") from None

    def _build(self, spec: Oak) -> Any:
        dai, fps = self.dai, spec.rate_hz
        pipeline = dai.Pipeline(self.device)
        cam = pipeline.create(dai.node.Camera).build(dai.CameraBoardSocket.CAM_A)
        left = pipeline.create(dai.node.Camera).build(dai.CameraBoardSocket.CAM_B)
        right = pipeline.create(dai.node.Camera).build(dai.CameraBoardSocket.CAM_C)
        stereo = pipeline.create(dai.node.StereoDepth).build(left.requestOutput(MONO_SIZE, fps=fps),
                                                             right.requestOutput(MONO_SIZE, fps=fps))
        stereo.setDepthAlign(dai.CameraBoardSocket.CAM_A)
        stereo.setOutputSize(*self.size)
        sync = pipeline.create(dai.node.Sync)
        sync.setSyncThreshold(timedelta(seconds=0.5 / fps))
        cam.requestOutput(self.size, dai.ImgFrame.Type.BGR888i, fps=fps).link(sync.inputs["color"])
        stereo.depth.link(sync.inputs["depth"])
        if spec.detector_model:
            archive = dai.NNArchive(spec.detector_model)
            nn = pipeline.create(dai.node.DetectionNetwork)
            nn.setNNArchive(archive)
            nn.setConfidenceThreshold(spec.detector_threshold)
            cam.requestOutput(tuple(archive.getInputSize()), dai.ImgFrame.Type.BGR888p, dai.ImgResizeMode.STRETCH,
                              fps=fps).link(nn.input)
            nn.out.link(sync.inputs["people"])
        self.queue = sync.out.createOutputQueue(maxSize=2, blocking=False)
        return pipeline

    def frames(self) -> RgbdCapture | None:
        try:
            if not self.pipeline.isRunning():
                raise DeviceFault("usb-unplugged", "OAK: the pipeline stopped (the camera is gone)")
            group = self.queue.tryGet()
        except RuntimeError as exc:  # XLink's error when the device goes away
            raise DeviceFault("usb-unplugged", f"OAK: {exc}") from None
        if group is None:
            time.sleep(WAIT_S / 4)
            return None
        color = np.ascontiguousarray(group["color"].getCvFrame())
        depth = np.ascontiguousarray(group["depth"].getFrame(), dtype=np.uint16)
        boxes = None
        if "people" in group.getMessageNames():
            rows = [(d.xmin, d.ymin, d.xmax, d.ymax, d.label, d.confidence) for d in group["people"].detections]
            boxes = person_boxes(rows, self.person_label, self.size)
        return RgbdCapture(color, depth, boxes)

    def close(self) -> None:
        pipeline, device = getattr(self, "pipeline", None), getattr(self, "device", None)
        try:
            if pipeline is not None:
                pipeline.stop()
        except RuntimeError:
            pass
        try:
            if device is not None:
                device.close()
        except RuntimeError:
            pass
