"""``fusewatch calibrate laser``: the laser <-> camera transform (Phi, Delta) from a checkerboard
seen by both, written into the calibration file under ``laser``, and the laser's mount to put in
``[workers.detect.laser_mount]``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from service.errors import CalibrationError

if TYPE_CHECKING:
    from schemas.messages import Intrinsics
    from service.config import FusewatchConfig

Pair = tuple[np.ndarray, np.ndarray, float, float]  # image, ranges, angle_min, angle_step
Guess = tuple[np.ndarray, np.ndarray]  # the solver's start: (Phi, Delta)


def sim_pairs(count: int, seed: int) -> tuple[Iterator[Pair], Any]:
    """The simulator's target, seen through the simulator's rig (whose true transform is returned)."""
    from drivers.sim import rig
    from drivers.sim.frames import LASER_ANGLES
    from service.detect.measurement.camera import CameraPose
    from service.laser.calibration import Extrinsics, nominal
    from service.laser.sim_target import views

    phi, delta = nominal(CameraPose(height_m=rig.CAMERA_HEIGHT_M), CameraPose(height_m=rig.LASER_HEIGHT_M))
    truth = Extrinsics(phi, delta, 0.0)
    step = float(LASER_ANGLES[1] - LASER_ANGLES[0])
    gen = ((img, scan, float(LASER_ANGLES[0]), step) for img, scan in
           views(truth, rig.RGB_INTRINSICS, rig.RGB_SIZE, count, seed, rig.CAMERA_HEIGHT_M, LASER_ANGLES))
    return gen, truth


def recorded_pairs(path: Path, rgbd_key: str, laser_key: str, max_skew_ms: float = 50.0) -> Iterator[Pair]:
    """Colour frames and the laser scan nearest in capture time, from a recording."""
    from schemas import LaserScan, RGBDFrame, decode
    from service.recording import read_recording

    scans: list[tuple[int, LaserScan]] = []
    frames: list[tuple[int, RGBDFrame]] = []
    for rec in read_recording(path):
        if rec.key.endswith(laser_key):
            env = decode(rec.payload, LaserScan)
            scans.append((env.header.stamp_ns, env.body))
        elif rec.key.endswith(rgbd_key):
            fr = decode(rec.payload, RGBDFrame)
            frames.append((fr.header.stamp_ns, fr.body))
    for stamp, frame in frames[::5]:  # a still board: one frame in five is plenty
        if not scans:
            break
        j = int(np.argmin([abs(s - stamp) for s, _ in scans]))
        if abs(scans[j][0] - stamp) <= max_skew_ms * 1e6:
            s = scans[j][1]
            yield frame.color, s.ranges_m, s.angle_min_rad, s.angle_increment_rad


def _views(args: argparse.Namespace, cfg: FusewatchConfig, guess: Guess) -> tuple[Iterable[Pair], Intrinsics, Any, Guess]:
    """The board's views (image, scan) from the simulator or a recording, the camera's
    intrinsics, the simulator's true answer (None from a recording) and the solver's start."""
    if args.sim:
        from scipy.spatial.transform import Rotation

        from drivers.sim import rig

        pairs, truth = sim_pairs(args.views, cfg.sim.seed)
        # the simulator's rig is the nominal one: start the solver away from it, as a real rig's would be
        start = (Rotation.from_euler("xyz", [3.0, -3.0, 4.0], degrees=True).as_matrix() @ guess[0], guess[1] + 0.05)
        return pairs, rig.RGB_INTRINSICS, truth, start
    if args.recording:
        from schemas import RGBDFrame, decode
        from service.recording import read_recording

        rgbd_key, laser_key = f"raw/rgbd/{cfg.workers.fusion.rgbd}", f"raw/laser/{cfg.workers.detect.laser}"
        first = next((decode(r.payload, RGBDFrame).body for r in read_recording(Path(args.recording))
                      if r.key.endswith(rgbd_key)), None)
        if first is None:
            raise CalibrationError(f"{args.recording}: no {rgbd_key} frames")
        return recorded_pairs(Path(args.recording), rgbd_key, laser_key), first.intrinsics, None, guess
    raise CalibrationError("give --sim (the simulator's target) or --recording FILE.mcap "
                           "(raw/rgbd/** and raw/laser/** while showing the checkerboard in many poses)")


def cmd_calibrate_laser(args: argparse.Namespace) -> int:
    from service.arguments import config_from_args
    from service.detect.measurement.camera import CameraPose
    from service.fusion.calibration import update_calibration
    from service.laser.calibration import board_plane, board_points, laser_mount, nominal, rotation_error_deg, solve

    cfg = config_from_args(args)
    dc = cfg.workers.detect
    camera = CameraPose.of(dc.camera)
    pairs, k, truth, guess = _views(args, cfg, nominal(camera, CameraPose.of(dc.laser_mount)))
    planes, points, skipped = [], [], 0
    for image, ranges, a0, da in pairs:
        plane, pts = board_plane(image, k), board_points(ranges, a0, da)
        if plane is None or pts is None:
            skipped += 1
            continue
        planes.append(plane)
        points.append(pts)
    try:
        fit = solve(planes, points, *guess)
    except ValueError as exc:
        raise CalibrationError(f"calibrate laser: {exc} ({skipped} skipped: board not found)") from None
    np.set_printoptions(precision=4, suppress=True)
    print(f"{len(planes)} views ({skipped} skipped); laser points off their board's plane: {fit.residual_m * 100:.2f} cm RMS")
    print(f"Phi =\n{fit.phi}\nDelta = {fit.delta}")
    if truth is not None:
        print(f"against the simulator's truth: rotation {rotation_error_deg(fit.phi, truth.phi):.3f}°, "
              f"translation {np.abs(fit.delta - truth.delta).max() * 100:.2f} cm")
    mount = laser_mount(fit, camera)
    print("[workers.detect.laser_mount]\n" + "\n".join(f"{key} = {v}" for key, v in mount.items()))
    out = update_calibration(args.out, cfg.robot, "laser", {
        "sensor": dc.laser, "phi": fit.phi.round(6).tolist(), "delta": fit.delta.round(5).tolist(),
        "residual_m": round(fit.residual_m, 5), "views": len(planes), "mount": mount})
    print(f"wrote laser into {out}", file=sys.stderr)
    return 0


def add_parser(csub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from service.arguments import add_bus_args, add_source_args

    p = csub.add_parser("laser", help="laser <-> camera (Phi, Delta) from a checkerboard seen by both")
    add_bus_args(p)
    add_source_args(p, "the simulator's target", "raw/rgbd/** and raw/laser/** of the board in many poses")
    p.add_argument("--views", type=int, default=80, help="simulated board poses (the error falls as their number grows)")
    p.add_argument("--out", "-o", default="calibration.json")
    p.set_defaults(func=cmd_calibrate_laser)
