"""Luxonis OAK-D (depthai, the optional extra ``[oak]``): colour with stereo depth aligned to it on
the camera, published as RGBDFrame with the camera's intrinsics; optionally the people the
camera's own detection network found on each frame, which ``workers.detect.detector = "camera"``
takes in place of running a detector on the host (the OAK's selling point)."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from pydantic import Field

from drivers.optional import load, missing
from drivers.rgbd_sdk import SdkRgbd, SdkRgbdStep
from service.config.kinds import UsbIds, driver, missing_file
from service.runtime import Step

if TYPE_CHECKING:
    from drivers.rgbd_emulator import EmulatedRgbd
    from service.config.models import FusewatchConfig

INSTALL = "pip install 'fusewatch[oak]' (depthai ships aarch64 wheels for the Pi and the Jetson)"


@driver(sensor="rgbd")
class Oak(SdkRgbd):
    """A Luxonis OAK-D (Lite, Pro, S2) on USB."""

    # the Myriad X before its firmware is loaded, and after (depthai's udev rule names the vendor)
    usb_ids: ClassVar[UsbIds] = {(0x03E7, 0x2485): {}, (0x03E7, 0xF63B): {"part": "booted"}}

    kind: Literal["oak"] = "oak"
    width: int = Field(640, gt=0)
    height: int = Field(400, gt=0, description="colour height (the OAK-D's stereo pair is 640x400)")
    detector_model: str | None = Field(None, description="an NN archive (.tar.xz) of a person detector run on the "
                                                         "camera; emulated: an ONNX model run on the host in its place")
    person_label: int = Field(0, ge=0, description="the network's label for a person (COCO models: 0)")
    detector_threshold: float = Field(0.5, ge=0, le=1)

    def make_step(self, cfg: FusewatchConfig) -> Step:
        if self.emulate:
            return SdkRgbdStep(self, self._emulator(cfg).open)
        dai = load("depthai", self.kind, INSTALL)
        from drivers.oak.camera import OakCamera

        return SdkRgbdStep(self, lambda: OakCamera(dai, self))

    def _emulator(self, cfg: FusewatchConfig) -> EmulatedRgbd:
        from drivers.rgbd_emulator import EmulatedRgbd as Emulated
        from drivers.sim.rgbd_source import SimRgbdSource

        detect = None
        if self.detector_model:
            from service.detect.detectors.onnx import OnnxDetector

            onnx = OnnxDetector(self.detector_model, score_threshold=self.detector_threshold, threads=1)

            def detect(color: np.ndarray) -> np.ndarray:
                d = onnx.detect(color)
                return np.hstack([d.boxes, d.scores[:, None]]).astype(np.float32)

        return Emulated(SimRgbdSource(cfg), self.rate_hz, detect)

    def problems(self) -> list[str]:
        found = missing_file(self.detector_model, "detector_model", self.name) if self.detector_model else None
        return ([found] if found else []) + ([] if self.emulate else missing("depthai", self.name, self.kind, INSTALL))
