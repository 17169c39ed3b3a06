"""FLIR Lepton 2.5 / 3.5 on a PureThermal board: its own radiometry (TLinear), published as
ThermalFrame in kelvin counts; no counts -> °C calibration is needed.

On opening, the driver turns TLinear on if it is off and reads its resolution (0.01 or 0.1 K a
count). The Lepton closes its shutter for a flat-field correction every few minutes (and when
its own temperature drifts): while the FFC status says so, frames are frozen, so they are
dropped and counted (``ffc_frames``). A Lepton without radiometry (2.0, 3.0) cannot turn
TLinear on: its frames are published as they come and health says ``not-radiometric``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from pydantic import Field

from drivers.device import DeviceFault
from drivers.lepton.protocol import (
    FORMAT,
    KELVIN_PER_COUNT,
    MODELS,
    PRODUCT_ID,
    RAD_TLINEAR_ENABLE,
    RAD_TLINEAR_RESOLUTION,
    RATE_HZ,
    SYS_FFC_STATUS,
    VENDOR_ID,
    Command,
    FfcStatus,
    pack,
    unpack,
)
from drivers.uvc import UvcCamera, V4l2Camera
from drivers.uvc_thermal import UvcThermal, UvcThermalStep
from service.config.kinds import UsbIds, driver
from service.runtime import Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

logger = logging.getLogger(__name__)

FFC_POLL_S = 0.25  # the FFC status is read this often: a shutter closes for about 0.4 s


@driver(sensor="thermal")
class Lepton(UvcThermal):
    """A FLIR Lepton 3.5 (160x120) or 2.5 (80x60) on a PureThermal USB board."""

    product: ClassVar[str] = "PureThermal board"
    video_ids: ClassVar[UsbIds] = {(VENDOR_ID, PRODUCT_ID): {}}

    kind: Literal["lepton"] = "lepton"
    model: Literal["3.5", "2.5"] = "3.5"
    emulate_ffc_every_s: float = Field(180.0, gt=0.5, description="the emulated camera's automatic FFC period")

    @property
    def image_size(self) -> tuple[int, int]:
        return MODELS[self.model].size

    def make_step(self, cfg: FusewatchConfig) -> Step:
        model = MODELS[self.model]
        if self.emulate:
            from drivers.lepton.emulator import LeptonEmulator
            from drivers.sim.thermal_source import scene_celsius

            emulator = LeptonEmulator(model, scene_celsius(cfg, model.size), ffc_every_s=self.emulate_ffc_every_s)
            return LeptonStep(self, emulator.open)
        return LeptonStep(self, lambda: V4l2Camera(self.node(), FORMAT, model.size, RATE_HZ))


def read_command(camera: UvcCamera, command: Command) -> int:
    return unpack(camera.get_control(command.unit, command.selector, command.size))


def ffc_status_name(status: int) -> str:
    try:
        return FfcStatus(status).name.lower()
    except ValueError:
        return f"unknown ({status})"


class LeptonStep(UvcThermalStep):
    def __init__(self, spec: Lepton, open_camera: Callable[[], UvcCamera]) -> None:
        model = MODELS[spec.model]
        self.size = model.size
        self.frame_bytes = model.size[0] * model.size[1] * 2
        super().__init__(spec, open_camera)
        self.next_status = 0.0
        self.in_ffc = False
        self.info.update(ffc=0, ffc_frames=0, tlinear=False)

    def set_up(self, camera: UvcCamera) -> None:
        try:
            if not read_command(camera, RAD_TLINEAR_ENABLE):
                camera.set_control(RAD_TLINEAR_ENABLE.unit, RAD_TLINEAR_ENABLE.selector, pack(1))
            on = bool(read_command(camera, RAD_TLINEAR_ENABLE))
            resolution = read_command(camera, RAD_TLINEAR_RESOLUTION)
        except DeviceFault as fault:
            if fault.kind != "control-failed":
                raise
            on, resolution = False, 1
            logger.warning("%s: the Lepton does not take TLinear (%s): not a radiometric Lepton", self.spec.name, fault)
        self.kelvin_per_count = KELVIN_PER_COUNT.get(resolution, 0.01)
        self.info.update(tlinear=on, kelvin_per_count=self.kelvin_per_count)
        self.flag("not-radiometric", not on)
        self.next_status = 0.0

    def ready(self, camera: UvcCamera) -> bool:
        now = time.monotonic()
        if now >= self.next_status:
            self.next_status = now + FFC_POLL_S
            status = read_command(camera, SYS_FFC_STATUS)
            busy = status in (FfcStatus.BUSY, FfcStatus.COLLECTING)
            if busy and not self.in_ffc:
                self.info["ffc"] = int(self.info["ffc"]) + 1
            self.in_ffc = busy
            self.flag("flat-field-correction", busy)  # the camera is blind for a moment: said, not hidden
            self.info["ffc_status"] = ffc_status_name(status)
        if self.in_ffc:
            self.info["ffc_frames"] = int(self.info["ffc_frames"]) + 1
        return not self.in_ffc

    def counts(self, raw: np.ndarray) -> np.ndarray:
        w, h = self.size
        return raw.view("<u2").reshape(h, w).astype(np.uint16)
