"""``fusewatch calibrate thermal``: the two-circle target procedure; writes the calibration file."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from service.arguments import add_bus_args, add_source_args, config_from_args

Pair = tuple[str, np.ndarray, np.ndarray, np.ndarray]  # name, colour, depth m, thermal °C


def sim_pairs(seed: int, per_distance: int) -> Iterator[Pair]:
    """Pairs of the simulator's target scene: every distance, ``per_distance`` poses each."""
    from drivers.sim.frames import make_cache, rgbd_frame, thermal_frame, thermal_message
    from drivers.sim.render import rgb_view, thermal_view
    from drivers.sim.scene import TARGET_DISTANCES, TARGET_DWELL_S, build_scene
    from schemas.messages import mm_to_m
    from service.config import SimScene

    scene = build_scene(SimScene(scenario="target", seed=seed))
    rc, tc = make_cache(rgb_view(), scene, True, False), make_cache(thermal_view(), scene, False, True)
    n = len(TARGET_DISTANCES)
    for cycle in range(per_distance):
        for i in range(n):
            t = (cycle * n + i) * TARGET_DWELL_S + TARGET_DWELL_S / 2
            color, depth, _ = rgbd_frame(scene, rc, t, cycle * n + i)
            counts, _ = thermal_frame(scene, tc, t, cycle * n + i)
            yield (f"sim t={t:.0f}s d={TARGET_DISTANCES[i]}m", color, mm_to_m(depth), thermal_message(counts).celsius())


def recorded_pairs(path: Path, rgbd_key: str, thermal_key: str, max_skew_ms: float) -> Iterator[Pair]:
    """RGB-D / thermal pairs from an MCAP recording, nearest in capture time."""
    from schemas import RGBDFrame, ThermalFrame, decode
    from service.errors import CalibrationError
    from service.recording import read_recording

    thermal: list[tuple[int, np.ndarray]] = []
    rgbd: list[tuple[int, RGBDFrame]] = []
    for rec in read_recording(path):
        if rec.key.endswith(thermal_key):
            th = decode(rec.payload, ThermalFrame)
            thermal.append((th.header.stamp_ns, th.body.celsius()))
        elif rec.key.endswith(rgbd_key):
            rg = decode(rec.payload, RGBDFrame)
            rgbd.append((rg.header.stamp_ns, rg.body))
    used: set[int] = set()
    for stamp, frame in rgbd:
        if not thermal:
            break
        j = int(np.argmin([abs(s - stamp) for s, _ in thermal]))
        if abs(thermal[j][0] - stamp) > max_skew_ms * 1e6 or j in used:
            continue
        used.add(j)
        depth = frame.depth_m()
        if depth is None:
            raise CalibrationError(f"{path}: {rgbd_key} is a colour camera with no depth; the thermal calibration needs depth")
        yield f"{path.name}@{stamp}", frame.color, depth, thermal[j][1]


def cmd_calibrate(args: argparse.Namespace) -> int:
    from service.errors import CalibrationError
    from service.fusion.calibrate import Skipped, document, fit, measure_pair, table
    from service.fusion.calibration import write_calibration

    cfg = config_from_args(args)
    fc = cfg.workers.fusion
    if args.sim:
        pairs = sim_pairs(cfg.sim.seed, args.per_distance)
    elif args.recording:
        pairs = recorded_pairs(Path(args.recording), f"raw/rgbd/{fc.rgbd}", f"raw/thermal/{fc.thermal}", fc.max_skew_ms)
    else:
        raise CalibrationError("give --sim (the simulator's target scene) or --recording FILE.mcap "
                               "(record raw/rgbd/** and raw/thermal/** while moving the target)")
    rows, skipped = [], []
    thermal_size = (320, 240)
    for name, color, depth, thermal in pairs:
        thermal_size = (thermal.shape[1], thermal.shape[0])
        r = measure_pair(name, color, depth, thermal, thermal_size)
        if isinstance(r, Skipped):
            skipped.append(r)
            print(f"skipped {r.name}: {r.why}", file=sys.stderr)
        else:
            rows.append(r)
    result = fit(rows, skipped, thermal_size)
    print(table(result))
    doc = document(result, cfg.robot, {"rgbd": fc.rgbd, "thermal": fc.thermal})
    if Path(args.out).is_file():  # the cameras' radiometric models stay: they are another calibration
        from service.fusion.calibration import load_calibration

        kept = load_calibration(args.out).doc.get("radiometric")
        if kept:
            doc["radiometric"] = kept
    out = write_calibration(args.out, doc)
    print(f"wrote {out} (version {doc['version']}, {len(rows)} pairs, {len(skipped)} skipped)")
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("calibrate", help="calibrate a rig (thermal <-> RGB-D, a thermal camera's counts -> °C)")
    csub = p.add_subparsers(dest="what", required=True)
    t = csub.add_parser("thermal", help="two-circle target: rotation, magnification, corrections, v(d)")
    add_bus_args(t)
    add_source_args(t, "use the simulator's target scene", "pairs from a recording of the target")
    t.add_argument("--per-distance", type=int, default=5, help="simulated poses per distance")
    t.add_argument("--out", "-o", default="calibration.json")
    t.set_defaults(func=cmd_calibrate)
    from service.tools import calibrate_laser, calibrate_radar_tof, radiometric

    radiometric.add_parser(csub)
    calibrate_laser.add_parser(csub)
    calibrate_radar_tof.add_parser(csub)
