"""One RGB-D frame and its thermal frame into a FusedFrame: the fusion step's algorithm.

Thermal frames wait in a small buffer (as °C); each RGB-D frame takes the latest captured at or
before it within the allowed skew, which is registered into the RGB frame with the
depth-dependent correction, and the unified image is made. Every pairing outcome is counted by
reason.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from schemas import FusedFrame, RGBDFrame, ThermalFrame
from service.config.forms import Form
from service.fusion.calibration import CalibrationFile
from service.fusion.pairing import PairingBuffer
from service.fusion.register import Registrar
from service.fusion.unified import unify

SKEW_WINDOW = 300  # frames of skew kept for the health summary


class Fuser:
    def __init__(self, calib: CalibrationFile | None, form: Form, max_skew_ms: float) -> None:
        self.calib, self.form = calib, form
        self.model = calib.thermal if calib is not None else None
        self.buffer: PairingBuffer[np.ndarray] = PairingBuffer(int(max_skew_ms * 1e6))
        self.registrar: Registrar | None = None
        self.skews_ms: deque[float] = deque(maxlen=SKEW_WINDOW)

    def add_thermal(self, stamp_ns: int, frame: ThermalFrame) -> bool:
        """Keep the frame for pairing; False (not kept) when it is not the calibrated camera's size:
        registering it with another camera's model would put temperatures in the wrong places."""
        m = self.model
        if m is not None and frame.counts.shape != (m.thermal_height, m.thermal_width):
            return False
        self.buffer.add(stamp_ns, frame.celsius())
        return True

    def fuse(self, stamp_ns: int, frame: RGBDFrame, timings: dict[str, float]) -> FusedFrame:
        t0 = time.perf_counter()
        h, w = frame.color.shape[:2]
        depth = frame.depth_m()
        thermal_rgb = None
        pairing = self.buffer.pair(stamp_ns) if self.model is not None else None
        if self.model is not None and pairing is not None and pairing.item is not None:
            if self.registrar is None or self.registrar.size != (w, h):
                self.registrar = Registrar(self.model, (w, h))
            thermal_rgb = self.registrar.warp(pairing.item, depth)
            self.skews_ms.append(pairing.skew_ns / 1e6)
        t1 = time.perf_counter()
        unified = unify(self.form, frame.color, thermal_rgb, depth)
        t2 = time.perf_counter()
        timings.update(register=t1 - t0, unify=t2 - t1, fuse_total=t2 - t0)
        return FusedFrame(color=frame.color, depth_m=depth, thermal_c=thermal_rgb, unified=unified, detections=frame.detections,
                          unified_form=str(self.form), intrinsics=frame.intrinsics,
                          calibration_version=self.calib.version if self.calib else "",
                          thermal_stamp_ns=pairing.stamp_ns if pairing else 0, skew_ns=pairing.skew_ns if pairing else 0)

    def summary(self) -> dict[str, float | int]:
        """Pairing outcomes and the skew of the recent pairs, for health."""
        out: dict[str, float | int] = {f"pairing.{reason}": n for reason, n in self.buffer.counts.items()}
        if self.skews_ms:
            a = np.abs(np.fromiter(self.skews_ms, float))
            out["skew_ms.p50"] = float(np.percentile(a, 50))
            out["skew_ms.max"] = float(a.max())
        return out
