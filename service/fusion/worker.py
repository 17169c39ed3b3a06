"""Fusion worker: RGB-D + the thermal frame at or before it -> FusedFrame on fused/<rgbd id>; serves q/calibration."""

from __future__ import annotations

import time
from collections.abc import Mapping

from schemas import Calibration, Header, Message, RGBDFrame, ThermalFrame
from service import keys
from service.config import FusewatchConfig, FusionWorker
from service.config.forms import parse_form
from service.config.kinds import worker
from service.fusion.calibration import CalibrationFile, load_calibration
from service.fusion.fuse import Fuser
from service.fusion.thermal_model import SIM_RIG
from service.runtime import Answer, Context, Emit, Step


def resolve_calibration(cfg: FusewatchConfig) -> CalibrationFile | None:
    """The configured calibration file; the simulator's true rig when simulated and none is set.

    A bad file raises CalibrationError: the operator must see it, not a silent fallback.
    """
    fc = cfg.workers.fusion
    if fc.calibration:
        return load_calibration(fc.calibration)
    if fc.uses_sim_rig(cfg):
        thermal = cfg.sensor(fc.thermal)
        size = thermal.image_size if thermal is not None else None
        model = SIM_RIG.at_size(*size) if size is not None else SIM_RIG  # an emulated camera at its own size
        return CalibrationFile(version="sim-truth", thermal=model, doc={"thermal": model.to_dict()})
    return None


class FusionStep(Step):
    def __init__(self, fc: FusionWorker, calib: CalibrationFile | None) -> None:
        super().__init__()
        self.fc, self.calib = fc, calib
        self.fuser = Fuser(calib, parse_form(fc.unified), fc.max_skew_ms)
        self.rgbd_key, self.thermal_key = keys.raw("rgbd", fc.rgbd), keys.raw("thermal", fc.thermal)
        self.fused_key = keys.fused(fc.rgbd)
        ports = fc.wiring(calibrated=calib is not None)
        self.inputs, self.outputs = ports.inputs, ports.outputs
        self.flag("thermal-uncalibrated", self.fuser.model is None)

    def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
        if isinstance(body, ThermalFrame):
            kept = self.fuser.add_thermal(header.stamp_ns, body)
            if not kept:  # counted and said: a camera swapped without a new calibration
                self.decode_errors["thermal-size"] = self.decode_errors.get("thermal-size", 0) + 1
                h, w = body.counts.shape
                model = self.fuser.model
                assert model is not None
                self.info["thermal_size_problem"] = (f"thermal frames are {w}x{h}, the calibration is for "
                                                     f"{model.thermal_width}x{model.thermal_height}: calibrate this camera")
            self.flag("thermal-size-mismatch", not kept)
            return []
        assert isinstance(body, RGBDFrame)
        fused = self.fuser.fuse(header.stamp_ns, body, ctx.timings)
        self.info.update(self.fuser.summary())
        return [Emit(self.fused_key, fused, header.stamp_ns, header.frame_id, header.stages)]

    def queries(self) -> Mapping[str, Answer]:
        calib = self.calib
        if calib is None:
            return {}
        msg = Calibration(version=calib.version, path=calib.path, sections=calib.doc)
        return {keys.Q_CALIBRATION: lambda _params: [Emit(keys.Q_CALIBRATION, msg, time.time_ns())]}


@worker("fusion")
def build(cfg: FusewatchConfig) -> Step:
    return FusionStep(cfg.workers.fusion, resolve_calibration(cfg))
