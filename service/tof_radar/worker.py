"""ToF + radar worker (the tof-radar rig): each ToF frame with the newest radar targets becomes the
rig's fused frame on fused/<tof>: the amplitude as the image, depth along the optical axis, and
the 3-channel image (depth, amplitude, radar image) as its unified image."""

from __future__ import annotations

import time

import numpy as np

from schemas import FusedFrame, Header, Message, RadarTargets, ToFFrame
from service import keys
from service.config import FusewatchConfig
from service.config.kinds import worker
from service.config.workers import CameraMount, TofWorker
from service.detect.detectors.depth import cluster_mask, clusters
from service.detect.measurement.camera import CameraPose
from service.errors import CalibrationError
from service.fusion.calibration import load_calibration
from service.radar.frames import target_base_xyz
from service.runtime import Context, Emit, Step
from service.tof_radar.radar_image import FORM, amplitude_bgr, radar_image, range_to_z, target_columns, three_channel, voronoi_x


class TofStep(Step):
    def __init__(self, tc: TofWorker, camera: CameraMount, radar_to_tof: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        super().__init__()
        self.tc = tc
        self.radar_to_tof = radar_to_tof  # (R, t): tof optical = R radar + t, from the calibration file
        self.pose = CameraPose.of(camera)
        ports = tc.wiring()
        self.inputs, self.outputs = ports.inputs, ports.outputs
        self.targets: RadarTargets | None = None

    def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
        if isinstance(body, RadarTargets):
            self.targets = body
            return []
        assert isinstance(body, ToFFrame)
        t0 = time.perf_counter()
        z = range_to_z(body.depth_m, body.intrinsics)
        _, regions = clusters(z, body.intrinsics, self.pose)
        fg = cluster_mask(z.shape, regions)  # the people-sized clusters: what the radar image shows
        targets = None if "radar" in ctx.stale else self.targets
        if targets is not None and targets.targets:
            if self.radar_to_tof is not None:  # calibrated: straight from the radar's frame into the camera's
                r, tr = self.radar_to_tof
                opt = np.array([t.xyz_m for t in targets.targets], float) @ r.T + tr
                front = opt[:, 2] > 0.1
                u = body.intrinsics.fx * opt[:, 0] / np.where(front, opt[:, 2], 1.0) + body.intrinsics.cx
            else:
                xyz = target_base_xyz(targets.targets)
                u, front = target_columns(xyz, self.pose, body.intrinsics)
            v = np.array([t.radial_velocity_mps for t in targets.targets], float)
            diagram = voronoi_x(u[front], v[front], z.shape[1])
        else:
            diagram = voronoi_x(np.zeros(0), np.zeros(0), z.shape[1])
        radar = radar_image(diagram, fg)
        fused = FusedFrame(color=amplitude_bgr(body.amplitude), depth_m=z, unified=three_channel(z, body.amplitude, radar),
                           unified_form=FORM, intrinsics=body.intrinsics)
        ctx.observe("early_fusion", time.perf_counter() - t0)
        self.info["foreground_px"] = int(fg.sum())
        self.flag("radar-stale", "radar" in ctx.stale)
        return [Emit(keys.fused(self.tc.tof), fused, header.stamp_ns, header.frame_id, header.stages)]


def radar_to_tof(path: str | None) -> tuple[np.ndarray, np.ndarray] | None:
    """The calibrated radar -> ToF transform, or None without a file (a bad one is one line)."""
    if path is None:
        return None
    cal = load_calibration(path)
    sec = cal.doc.get("radar_tof")
    if sec is None:
        raise CalibrationError(f"{path}: radar_tof: missing; run `fusewatch calibrate radar-tof`")
    try:
        r, t = np.asarray(sec["rotation"], float), np.asarray(sec["translation"], float)
    except (KeyError, TypeError, ValueError):
        raise CalibrationError(f"{path}: radar_tof: needs rotation (3x3) and translation (3)") from None
    if r.shape != (3, 3) or t.shape != (3,) or not np.allclose(r @ r.T, np.eye(3), atol=1e-4):
        raise CalibrationError(f"{path}: radar_tof.rotation: not a 3x3 rotation, or translation not 3 numbers")
    return r, t


@worker("tof")
def build(cfg: FusewatchConfig) -> Step:
    return TofStep(cfg.workers.tof, cfg.workers.detect.camera, radar_to_tof(cfg.workers.tof.calibration))
