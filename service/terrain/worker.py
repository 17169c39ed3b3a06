"""Terrain worker: each colour frame with its thermal frame (the latest at or before it) becomes
a registered pair (unwrapped to the 360° panorama on an omni rig, published as fused/<color> for
the person detector), and every 1/rate_hz seconds a Terrain message on `terrain`."""

from __future__ import annotations

import time

import numpy as np

from schemas import FusedFrame, Header, Message, RGBDFrame, ThermalFrame
from schemas.messages import Intrinsics
from service import keys
from service.config import FusewatchConfig
from service.config.kinds import worker
from service.config.workers import TerrainWorker
from service.fusion.pairing import PairingBuffer
from service.runtime import Context, Emit, Step
from service.terrain.analyze import Registered, TerrainAnalyzer
from service.terrain.panorama import Panorama

FORM = "panorama"


def panorama_intrinsics(p: Panorama) -> Intrinsics:
    """A panorama's 'intrinsics': pixels per radian of bearing and elevation, and where the
    horizon row is (a consumer that knows pinholes only gets angles that are right)."""
    rows, cols = p.shape
    el = p.elevation_rad
    per_rad = abs(rows - 1) / max(abs(float(el[0] - el[-1])), 1e-6)
    horizon = float(np.interp(0.0, el[::-1], np.arange(rows)[::-1])) if el[0] > el[-1] else 0.0
    return Intrinsics(fx=cols / (2 * np.pi), fy=per_rad, cx=0.0, cy=horizon)


class TerrainStep(Step):
    def __init__(self, tc: TerrainWorker) -> None:
        super().__init__()
        self.tc = tc
        self.analyzer = TerrainAnalyzer(tc)
        self.omni = tc.color_omni is not None
        ports = tc.wiring()
        self.inputs, self.outputs = ports.inputs, ports.outputs
        self.pano_key = keys.fused(tc.color)
        self.publishes_panorama = tc.publishes_panorama
        self.thermal: PairingBuffer[ThermalFrame] = PairingBuffer(int(tc.max_skew_ms * 1e6), size=4)
        self.last_terrain_ns = 0
        self.info["pairs"] = 0

    def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
        if isinstance(body, ThermalFrame):
            self.thermal.add(header.stamp_ns, body)
            return []
        due = header.stamp_ns - self.last_terrain_ns >= 1e9 / self.tc.rate_hz
        if not (due or self.publishes_panorama):  # nothing to publish from this frame: no work on it
            return []
        t0 = time.perf_counter()
        if isinstance(body, FusedFrame):
            thermal, skew = body.thermal_c, body.skew_ns
        else:
            assert isinstance(body, RGBDFrame)
            pair = self.thermal.pair(header.stamp_ns)
            thermal, skew = (pair.item.celsius() if pair.item is not None else None), pair.skew_ns
        self.flag("no-thermal", thermal is None)  # nothing to fuse: said in health, no terrain published
        if thermal is None:
            return []
        bgr, celsius = body.color, thermal
        reg = self.analyzer.register(bgr, celsius)
        ctx.observe("register", time.perf_counter() - t0)
        self.info["pairs"] = int(self.info["pairs"]) + 1
        out: list[Emit] = []
        if self.publishes_panorama:
            out.append(Emit(self.pano_key, self.panorama_frame(reg, skew), header.stamp_ns, header.frame_id, header.stages))
        if due:
            self.last_terrain_ns = header.stamp_ns
            t1 = time.perf_counter()
            seg = self.analyzer.segment(reg)
            terrain = self.analyzer.terrain(reg, seg)
            ctx.observe("segment", time.perf_counter() - t1)
            self.info["vegetation_fraction"] = round(terrain.vegetation_fraction, 4)
            self.info["thresholds"] = ",".join(map(str, seg.thresholds))
            out.append(Emit(keys.TERRAIN, terrain, header.stamp_ns, header.frame_id, header.stages))
        return out

    def panorama_frame(self, reg: Registered, skew_ns: int) -> FusedFrame:
        assert reg.panorama is not None
        return FusedFrame(color=reg.bgr, thermal_c=reg.celsius, intrinsics=panorama_intrinsics(reg.panorama),
                          unified_form=FORM, bearing_rad=reg.panorama.bearing_rad.astype(np.float32), skew_ns=skew_ns)


@worker("terrain")
def build(cfg: FusewatchConfig) -> Step:
    return TerrainStep(cfg.workers.terrain)
