"""Orbbec Astra / Femto / Gemini (pyorbbecsdk, the optional extra ``[orbbec]``): colour with depth
aligned to it, published as RGBDFrame with the camera's intrinsics."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

from drivers.optional import load, missing
from drivers.rgbd_sdk import SdkRgbd, SdkRgbdStep
from service.config.kinds import UsbIds, driver
from service.runtime import Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

INSTALL = "pip install 'fusewatch[orbbec]' (pyorbbecsdk2, Orbbec SDK v2: aarch64 wheels for the Pi and the Jetson)"

# Orbbec's udev rules (pyorbbecsdk, scripts/env_setup/99-obsensor-libusb.rules) for the cameras named
MODELS = {0x0401: "astra", 0x0402: "astra_s", 0x0403: "astra_pro", 0x0404: "astra_mini", 0x0407: "astra_mini_s",
          0x0660: "astra_2", 0x0635: "femto", 0x0638: "femto_w", 0x0668: "femto_live", 0x0669: "femto_mega",
          0x066B: "femto_bolt", 0x0670: "gemini_2", 0x0800: "gemini_335", 0x0803: "gemini_336"}


@driver(sensor="rgbd")
class Orbbec(SdkRgbd):
    """An Orbbec Astra, Femto or Gemini depth camera on USB."""

    usb_ids: ClassVar[UsbIds] = {(0x2BC5, pid): {} for pid in MODELS}

    kind: Literal["orbbec"] = "orbbec"

    def make_step(self, cfg: FusewatchConfig) -> Step:
        if self.emulate:
            from drivers.rgbd_emulator import EmulatedRgbd
            from drivers.sim.rgbd_source import SimRgbdSource

            return SdkRgbdStep(self, EmulatedRgbd(SimRgbdSource(cfg), self.rate_hz).open)
        ob = load("pyorbbecsdk", self.kind, INSTALL)
        from drivers.orbbec.camera import OrbbecCamera

        return SdkRgbdStep(self, lambda: OrbbecCamera(ob, self))

    def problems(self) -> list[str]:
        return [] if self.emulate else missing("pyorbbecsdk", self.name, self.kind, INSTALL)
