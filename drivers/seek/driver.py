"""Seek Thermal Compact / Compact Pro over pyusb: corrected frames published as ThermalFrame.

The camera's counts are relative to its shutter, and no public conversion to °C holds from unit
to unit, so each camera has its own linear model: from the configuration, else from the
calibration file (``fusewatch calibrate radiometric`` writes it), else a nominal one that is
reported as uncalibrated.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from drivers.device import DeviceLink
from drivers.seek.camera import FrameCorrector, SeekCamera, frame_counter, frame_type
from drivers.seek.protocol import FLAT_FIELD_OFFSET, MODELS, VENDOR_ID, FrameType, Model
from schemas import ThermalFrame
from service.config.kinds import SensorSpec, UsbIds, driver, missing_file
from service.errors import DriverError
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

logger = logging.getLogger(__name__)

# Until the unit is calibrated: 0.02 °C a count with the flat-field level at 25 °C (the order of
# what users report); temperatures are then off by a few degrees.
NOMINAL_CELSIUS_PER_COUNT = 0.02
NOMINAL_CELSIUS_OFFSET = 25.0 - NOMINAL_CELSIUS_PER_COUNT * FLAT_FIELD_OFFSET


@driver(sensor="thermal")
class SeekThermal(SensorSpec):
    """A Seek Thermal Compact (207x154) or Compact Pro (320x240) on USB."""

    usb_ids: ClassVar[UsbIds] = {(VENDOR_ID, m.product_id): {"model": m.name} for m in MODELS.values()}

    kind: Literal["seek"] = "seek"
    model: Literal["compact", "compact_pro"] = "compact_pro"
    serial: str | None = Field(None, description="USB serial number, when several cameras are plugged in")
    celsius_per_count: float | None = Field(None, gt=0, description="this unit's response (else from the calibration file)")
    celsius_offset: float | None = None
    calibration: str | None = Field(None, description="calibration file with this unit's radiometric model "
                                                      "(default: workers.fusion.calibration)")
    emulate: bool = Field(False, description="an emulated camera that shows the simulated scene: no USB device needed")
    emulate_unit: int = Field(1, ge=0, description="the emulated unit (its response, noise and dead pixels)")

    @property
    def shows_sim_rig(self) -> bool:
        return self.emulate and self.model == "compact_pro"  # the Compact's 207x154 is not the sim rig's image

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return SeekStep(self, cfg)

    def problems(self) -> list[str]:
        # No device check: a camera that is not plugged in yet is waited for, not an error.
        found = missing_file(self.calibration, "calibration", self.name) if self.calibration else None
        if (self.celsius_per_count is None) != (self.celsius_offset is None):
            return [f"sensors.{self.name}: celsius_per_count and celsius_offset: give both or neither"]
        return [found] if found else []


def radiometric_model(spec: SeekThermal, cfg: FusewatchConfig) -> tuple[float, float, str]:
    """(celsius_per_count, celsius_offset, where it came from)."""
    from service.fusion.calibration import load_calibration

    if spec.celsius_per_count is not None and spec.celsius_offset is not None:
        return spec.celsius_per_count, spec.celsius_offset, "configuration"
    path = spec.calibration or cfg.workers.fusion.calibration
    if path and Path(path).is_file():
        found = load_calibration(path).radiometric.get(spec.name)
        if found is not None:
            return found.celsius_per_count, found.celsius_offset, f"calibration {path}"
    return NOMINAL_CELSIUS_PER_COUNT, NOMINAL_CELSIUS_OFFSET, "nominal (uncalibrated: run `fusewatch calibrate radiometric`)"


def simulated_scene(cfg: FusewatchConfig, model: Model) -> Callable[[], np.ndarray]:
    """What an emulated camera sees: the simulated scene's temperatures now, at the model's size."""
    from drivers.sim.thermal_source import scene_celsius

    return scene_celsius(cfg, model.size)


def usb_backend() -> Any:
    """pyusb's libusb backend, or a one-line error saying what to install."""
    import usb.backend.libusb1

    backend = usb.backend.libusb1.get_backend()
    if backend is None:
        raise DriverError("pyusb finds no libusb-1.0: install it (Debian/Raspberry Pi OS: `sudo apt install libusb-1.0-0`)")
    return backend


class SeekStep(Step):
    """Reads one frame a poll (the camera paces it, ~9 Hz) and publishes the images."""

    polls = True

    def __init__(self, spec: SeekThermal, cfg: FusewatchConfig, backend: Any = None) -> None:
        super().__init__()
        self.spec, self.model = spec, MODELS[spec.model]
        self.key = spec.key
        self.outputs = spec.outputs()
        if backend is None and spec.emulate:
            from drivers.seek.emulator import SeekEmulator

            backend = SeekEmulator(self.model, simulated_scene(cfg, self.model), unit=spec.emulate_unit)
        self.backend = backend if backend is not None else usb_backend()
        self.gain, self.offset, source = radiometric_model(spec, cfg)
        self.info["radiometric"] = source
        if source.startswith("nominal"):
            logger.warning("%s: temperatures use a nominal model: %s", spec.name, source)
        self.corrector = FrameCorrector(self.model)
        self.link: DeviceLink[SeekCamera] = DeviceLink(self, spec.name, "camera", self._open, SeekCamera.close)
        self.info.update(images=0, shutters=0, waiting_for_shutter=0)

    def _open(self) -> SeekCamera:
        camera = SeekCamera(self.model, self.backend, self.spec.serial)
        self.corrector = FrameCorrector(self.model)  # a new initialisation: a new first frame and shutter
        return camera

    def poll(self, ctx: Context) -> list[Emit]:
        got = self.link.read(SeekCamera.read_raw)
        if got is None:
            return []
        raw, stamp = got[1]
        self.link.data()
        kind = frame_type(self.model, raw)
        self.info["frame_counter"] = frame_counter(self.model, raw)
        if kind == FrameType.FIRST:
            self.info["dead_pixels"] = self.corrector.first(raw)
        elif kind == FrameType.SHUTTER:
            self.corrector.shutter(raw)
            self.info["shutters"] = int(self.info["shutters"]) + 1
        elif kind == FrameType.IMAGE:
            if not self.corrector.ready:
                self.info["waiting_for_shutter"] = int(self.info["waiting_for_shutter"]) + 1
                return []
            t0 = time.perf_counter()
            counts = self.corrector.image(raw)
            ctx.observe("correct", time.perf_counter() - t0)
            self.info["images"] = int(self.info["images"]) + 1
            body = ThermalFrame(counts=counts, celsius_per_count=self.gain, celsius_offset=self.offset)
            return [Emit(self.key, body, stamp, frame_id=self.spec.name)]
        return []

    def close(self) -> None:
        self.link.drop()
