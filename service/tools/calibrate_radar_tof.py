"""``fusewatch calibrate radar-tof``: the radar -> ToF transform from a corner reflector moved through
the shared field of view, written into the calibration file under ``radar_tof``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from service.errors import CalibrationError


def recorded_pairs(path: Path, tof_key: str, max_skew_ms: float = 40.0) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(radar-frame, ToF-frame) reflector positions: the strongest radar target and the ToF's
    brightest spot, nearest in capture time."""
    from schemas import RadarTargets, ToFFrame, decode
    from service.recording import read_recording
    from service.tof_radar.calibration import reflector_in_tof
    from service.tof_radar.radar_image import range_to_z

    radar: list[tuple[int, np.ndarray]] = []
    tof: list[tuple[int, np.ndarray]] = []
    for rec in read_recording(path):
        if rec.key.endswith("radar/targets"):
            env = decode(rec.payload, RadarTargets)
            if env.body.targets:
                best = max(env.body.targets, key=lambda t: t.snr_db)
                radar.append((env.header.stamp_ns, np.asarray(best.xyz_m, float)))
        elif rec.key.endswith(tof_key):
            fr = decode(rec.payload, ToFFrame)
            p = reflector_in_tof(range_to_z(fr.body.depth_m, fr.body.intrinsics), fr.body.amplitude, fr.body.intrinsics)
            if p is not None:
                tof.append((fr.header.stamp_ns, p))
    for stamp, p in radar:
        if not tof:
            break
        j = int(np.argmin([abs(s - stamp) for s, _ in tof]))
        if abs(tof[j][0] - stamp) <= max_skew_ms * 1e6:
            yield p, tof[j][1]


def cmd_calibrate_radar_tof(args: argparse.Namespace) -> int:
    from scipy.spatial.transform import Rotation

    from drivers.sim import rig
    from service.arguments import config_from_args
    from service.fusion.calibration import update_calibration
    from service.tof_radar.calibration import fit_rigid, nominal, sim_pairs

    cfg = config_from_args(args)
    truth = None
    if args.sim:
        r0, t0 = nominal(rig.CAMERA_HEIGHT_M, rig.RADAR_HEIGHT_M)
        # a real rig is never the nominal one: the simulated radar sits a little off it
        truth = (Rotation.from_euler("xyz", [2.0, -3.0, 1.5], degrees=True).as_matrix() @ r0, t0 + [0.05, -0.03, 0.02])
        pairs = list(sim_pairs(truth[0], truth[1], args.positions, cfg.sim.seed))
    elif args.recording:
        pairs = list(recorded_pairs(Path(args.recording), f"raw/tof/{cfg.workers.tof.tof}"))
    else:
        raise CalibrationError("give --sim (the simulator's reflector) or --recording FILE.mcap "
                               "(raw/tof/** and radar/targets while moving a corner reflector through the view)")
    try:
        r, t, res = fit_rigid(np.array([p for p, _ in pairs]).reshape(-1, 3), np.array([q for _, q in pairs]).reshape(-1, 3))
    except ValueError as exc:
        raise CalibrationError(f"calibrate radar-tof: {exc}") from None
    np.set_printoptions(precision=4, suppress=True)
    print(f"{len(pairs)} reflector positions; residual {res * 100:.1f} cm RMS (the radar's own noise)")
    print(f"R =\n{r}\nt = {t}")
    if truth is not None:
        err = float(np.degrees(Rotation.from_matrix(r @ truth[0].T).magnitude()))
        print(f"against the simulator's truth: rotation {err:.3f}°, translation {np.abs(t - truth[1]).max() * 100:.2f} cm")
    out = update_calibration(args.out, cfg.robot, "radar_tof", {
        "rotation": r.round(6).tolist(), "translation": t.round(5).tolist(), "residual_m": round(res, 4),
        "positions": len(pairs)})
    print(f"wrote radar_tof into {out}; set [workers.tof] calibration = \"{out}\"", file=sys.stderr)
    return 0


def add_parser(csub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from service.arguments import add_bus_args, add_source_args

    p = csub.add_parser("radar-tof", help="radar -> ToF camera transform from a corner reflector seen by both")
    add_bus_args(p)
    add_source_args(p, "the simulator's reflector", "raw/tof/** and radar/targets of a reflector moved around")
    p.add_argument("--positions", type=int, default=400, help="simulated reflector positions")
    p.add_argument("--out", "-o", default="calibration.json")
    p.set_defaults(func=cmd_calibrate_radar_tof)
