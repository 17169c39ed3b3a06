"""InfiRay P2 Pro / Topdon TC001: the camera's own radiometry (the lower half of each frame, in
1/64 K), published as ThermalFrame; no counts -> °C calibration is needed (the camera's stated
accuracy is ±2 °C or 2 %).

The camera streams two modes; only the 256x384 one carries temperatures. A camera in the other
mode, or another camera with the same USB id, sends frames of the wrong size: counted
(``short-frame``, ``frame_problem`` says the size) and the camera reopened in the right mode.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np

from drivers.infiray.protocol import FORMAT, FRAME_BYTES, FRAME_SIZE, KELVIN_PER_COUNT, PRODUCT_ID, RATE_HZ, SIZE, VENDOR_ID
from drivers.uvc import UvcCamera, V4l2Camera
from drivers.uvc_thermal import UvcThermal, UvcThermalStep
from service.config.kinds import UsbIds, driver
from service.runtime import Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


@driver(sensor="thermal")
class Infiray(UvcThermal):
    """An InfiRay P2 Pro or Topdon TC001 (256x192, 25 Hz) on USB."""

    product: ClassVar[str] = "InfiRay P2 Pro / Topdon TC001"
    video_ids: ClassVar[UsbIds] = {(VENDOR_ID, PRODUCT_ID): {}}
    id_note: ClassVar[str] = ("0bda:5830 is the id of a Realtek UVC bridge that some webcams use too: the driver "
                              "checks for the 256x384 radiometric frame")

    kind: Literal["infiray"] = "infiray"
    model: Literal["p2pro", "tc001"] = "p2pro"

    @property
    def image_size(self) -> tuple[int, int]:
        return SIZE

    def make_step(self, cfg: FusewatchConfig) -> Step:
        if self.emulate:
            from drivers.infiray.emulator import InfirayEmulator
            from drivers.sim.thermal_source import scene_celsius

            return InfirayStep(self, InfirayEmulator(scene_celsius(cfg, SIZE)).open)
        return InfirayStep(self, lambda: V4l2Camera(self.node(), FORMAT, FRAME_SIZE, RATE_HZ))


class InfirayStep(UvcThermalStep):
    size = SIZE
    frame_bytes = FRAME_BYTES
    kelvin_per_count = KELVIN_PER_COUNT

    def __init__(self, spec: Infiray, open_camera: Callable[[], UvcCamera]) -> None:
        super().__init__(spec, open_camera)

    def counts(self, raw: np.ndarray) -> np.ndarray:
        w, h = SIZE
        return raw[FRAME_BYTES // 2:].view("<u2").reshape(h, w).astype(np.uint16)
