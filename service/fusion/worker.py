"""Fusion worker: RGB-D + nearest thermal -> FusedFrame on fused/<rgbd id>.

Loop: thermal frames go into a small buffer (as °C); each RGB-D frame takes the nearest thermal
frame within the allowed skew, is registered, unified, and published. Every pairing outcome and
the skew are reported in health.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from schemas import Calibration, FusedFrame, Header, RGBDFrame, ThermalFrame
from service import keys
from service.config import FusewatchConfig
from service.errors import CalibrationError
from service.fusion.calibration import CalibrationFile, load_calibration
from service.fusion.model import SIM_RIG
from service.fusion.pairing import NearestBuffer
from service.fusion.register import Registrar, depth_to_m, kinect_lut
from service.fusion.unified import parse_form, unify
from service.node import Node

logger = logging.getLogger(__name__)


def resolve_calibration(cfg: FusewatchConfig) -> CalibrationFile | None:
    """The configured calibration file; the simulator's true rig when simulated and none is set."""
    fc = cfg.workers.fusion
    if fc.calibration:
        return load_calibration(fc.calibration)
    thermal = cfg.sensor(fc.thermal)
    if thermal is not None and thermal.kind == "sim_thermal" and fc.sim_truth_calibration:
        return CalibrationFile(version="sim-truth", thermal=SIM_RIG, doc={"thermal": SIM_RIG.to_dict()})
    return None


def run(node: Node) -> None:
    fc = node.cfg.workers.fusion
    try:
        calib = resolve_calibration(node.cfg)
    except CalibrationError as exc:
        # A bad file is an error the operator must see, not a silent fallback.
        node.error(str(exc))
        raise
    model = calib.thermal if calib else None
    if model is None:
        node.degraded.add("thermal-uncalibrated")
    form = parse_form(fc.unified)
    rgbd_sub = node.bus.subscribe(keys.raw("rgbd", fc.rgbd), RGBDFrame, depth=2)
    thermal_sub = node.bus.subscribe(keys.raw("thermal", fc.thermal), ThermalFrame, depth=4)
    pub = node.bus.publisher(keys.fused(fc.rgbd), FusedFrame)
    if calib is not None:
        cal_msg = Calibration(version=calib.version, path=calib.path, sections=calib.doc)
        node.bus.queryable(keys.Q_CALIBRATION, lambda _params: (cal_msg, Header(robot=node.cfg.robot, source=node.name,
                                                                                  stamp_ns=time.time_ns())))
    buffer: NearestBuffer[np.ndarray] = NearestBuffer(int(fc.max_skew_ms * 1e6))
    registrar: Registrar | None = None
    lut = kinect_lut()
    last_thermal = last_rgbd = time.monotonic()
    skews: list[float] = []
    while not node.stop.is_set():
        for ev in node.bus.events(timeout=0.5):
            if ev.sub is thermal_sub:
                buffer.add(ev.header.stamp_ns, ev.body.celsius())
                last_thermal = time.monotonic()
                continue
            if ev.sub is not rgbd_sub:
                continue
            last_rgbd = time.monotonic()
            t0 = time.perf_counter()
            frame: RGBDFrame = ev.body
            h, w = frame.depth.shape
            depth = depth_to_m(frame.depth, frame.depth_encoding, lut)
            thermal_rgb = None
            pairing = buffer.nearest(ev.header.stamp_ns) if model is not None else None
            if model is not None and pairing is not None and pairing.item is not None:
                if registrar is None or registrar.size != (w, h):
                    registrar = Registrar(model, (w, h))
                thermal_rgb = registrar.warp(pairing.item, depth)
                skews.append(pairing.skew_ns / 1e6)
            t1 = time.perf_counter()
            unified = unify(form, frame.color, thermal_rgb, depth)
            t2 = time.perf_counter()
            pub.put(FusedFrame(color=frame.color, depth_m=depth, thermal_c=thermal_rgb, unified=unified,
                               unified_form=str(form), intrinsics=frame.intrinsics,
                               calibration_version=calib.version if calib else "",
                               thermal_stamp_ns=pairing.stamp_ns if pairing else 0,
                               skew_ns=pairing.skew_ns if pairing else 0),
                    ev.header.stamp_ns, frame_id=ev.header.frame_id, stages=ev.header.stages)
            node.observe("register", t1 - t0)
            node.observe("unify", t2 - t1)
            node.observe("fuse_total", time.perf_counter() - t0)
        now = time.monotonic()
        _flag(node, "thermal-stale", model is not None and now - last_thermal > node.cfg.workers.detect.stale_after_s)
        _flag(node, "rgbd-stale", now - last_rgbd > node.cfg.workers.detect.stale_after_s)
        for reason, n in buffer.counts.items():
            node.info[f"pairing.{reason}"] = n
        if skews:
            a = np.abs(np.asarray(skews[-300:]))
            node.info["skew_ms.p50"] = float(np.percentile(a, 50))
            node.info["skew_ms.max"] = float(a.max())
            del skews[:-300]


def _flag(node: Node, name: str, on: bool) -> None:
    if on:
        node.degraded.add(name)
    else:
        node.degraded.discard(name)
