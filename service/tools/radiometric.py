"""``fusewatch calibrate radiometric``: a thermal camera's counts -> °C from references of known
temperature, written into the calibration file under ``radiometric.<sensor>``.

A reference is a recording of the camera looking at something of known temperature (a
blackbody, a water bath, a plate with a contact thermometer), and where it is in the image:
``FILE.mcap[@X,Y,W,H]=TEMP``. One recording can hold several references (one region each), or
each reference its own recording. The model is the least-squares line through the references'
median counts.
"""

from __future__ import annotations

import argparse
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service.errors import CalibrationError

REF = re.compile(r"^(?P<file>.+?)(@(?P<region>-?\d+,-?\d+,\d+,\d+))?=(?P<temp>-?\d+(\.\d+)?)$")
MIN_SPREAD_COUNTS = 20.0  # references closer than this in counts cannot fix a slope


@dataclass(frozen=True)
class Reference:
    path: Path
    region: tuple[int, int, int, int] | None  # x, y, w, h; None = the whole image
    temperature_c: float

    @staticmethod
    def parse(text: str) -> Reference:
        m = REF.match(text)
        if m is None:
            raise CalibrationError(f"reference {text!r}: expected FILE.mcap[@X,Y,W,H]=TEMP, e.g. bb.mcap@100,80,20,20=35.0")
        region = tuple(int(v) for v in m["region"].split(",")) if m["region"] else None
        return Reference(Path(m["file"]), region, float(m["temp"]))  # type: ignore[arg-type]


def reference_counts(ref: Reference, sensor: str) -> tuple[float, int]:
    """The median raw counts of the reference's region over every frame of SENSOR, and how many frames."""
    from schemas import ThermalFrame, decode
    from service.recording import read_recording

    if not ref.path.is_file():
        raise CalibrationError(f"{ref.path}: (file): no such recording")
    values = []
    for rec in read_recording(ref.path):
        if not rec.key.endswith(f"raw/thermal/{sensor}"):
            continue
        counts = decode(rec.payload, ThermalFrame).body.counts
        if ref.region is not None:
            x, y, w, h = ref.region
            if x < 0 or y < 0 or x + w > counts.shape[1] or y + h > counts.shape[0] or w == 0 or h == 0:
                raise CalibrationError(f"{ref.path}: region {ref.region}: outside the {counts.shape[1]}x{counts.shape[0]} image")
            counts = counts[y:y + h, x:x + w]
        values.append(float(np.median(counts)))
    if not values:
        raise CalibrationError(f"{ref.path}: (recording): no frames on raw/thermal/{sensor}; record that key")
    return float(np.median(values)), len(values)


def fit_line(counts: np.ndarray, temps: np.ndarray) -> tuple[float, float, np.ndarray]:
    """(celsius_per_count, celsius_offset, residuals °C) of the least-squares line temps ~ counts."""
    if counts.size < 2 or np.ptp(counts) < MIN_SPREAD_COUNTS:
        raise CalibrationError(f"the references span {np.ptp(counts) if counts.size else 0:.0f} counts: "
                               f"two or more of clearly different temperature are needed")
    gain, offset = np.polyfit(counts, temps, 1)
    if gain <= 0:
        raise CalibrationError(f"warmer references read fewer counts (slope {gain:.4g} °C/count): check the temperatures")
    return float(gain), float(offset), temps - (gain * counts + offset)


def cmd_radiometric(args: argparse.Namespace) -> int:
    from service.arguments import config_from_args
    from service.fusion.calibration import update_calibration

    cfg = config_from_args(args)
    refs = [Reference.parse(t) for t in args.references]
    measured = [reference_counts(r, args.sensor) for r in refs]
    counts = np.array([c for c, _ in measured])
    temps = np.array([r.temperature_c for r in refs])
    gain, offset, residuals = fit_line(counts, temps)
    for r, (c, n), res in zip(refs, measured, residuals):
        where = "whole image" if r.region is None else f"region {r.region}"
        print(f"{r.path.name} {where}: {c:.1f} counts over {n} frames = {r.temperature_c:.2f} °C (residual {res:+.3f} °C)")
    print(f"{args.sensor}: °C = counts x {gain:.6g} + {offset:.6g}")
    out = Path(args.out or cfg.workers.fusion.calibration or "calibration.json")
    entry = {"celsius_per_count": gain, "celsius_offset": offset, "residuals_c": [round(float(v), 4) for v in residuals],
             "references": [{"recording": str(r.path), "region": r.region, "temperature_c": r.temperature_c,
                             "counts": round(c, 2)} for r, (c, _) in zip(refs, measured)]}
    update_calibration(out, cfg.robot, "radiometric", entry, key=args.sensor)
    print(f"wrote radiometric.{args.sensor} into {out}")
    return 0


def add_parser(csub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from service.arguments import add_bus_args

    r = csub.add_parser("radiometric", help="a thermal camera's counts -> °C from references of known temperature")
    add_bus_args(r)
    r.add_argument("references", nargs="+", metavar="FILE.mcap[@X,Y,W,H]=TEMP",
                   help="a recording of the camera seeing a reference of known temperature (°C), where in the image")
    r.add_argument("--sensor", default="thermal0", help="the thermal sensor's name (its key raw/thermal/NAME)")
    r.add_argument("--out", "-o", help="calibration file to write into (default: workers.fusion.calibration, "
                                       "else calibration.json)")
    r.set_defaults(func=cmd_radiometric)
