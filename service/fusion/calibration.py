"""The versioned rig calibration file, written by ``fusewatch calibrate`` and read by the workers.

JSON, one object::

    {"format": "fusewatch-calibration/1", "version": "2026-12-14T04:30:00Z-ab12", "rig": "robot1",
     "sensors": {"rgbd": "rgbd0", "thermal": "thermal0"}, "created": "...",
     "thermal": {"rotation_rad": ..., "magnification": ..., "h_px": ..., "v_inf_px": ..., "c_pxm": ...,
                 "thermal_width": 320, "thermal_height": 240, "method": "paper-two-point",
                 "residuals_px": {...}, "rows": [...]},
     "opencv": {...},            # optional: intrinsics/extrinsics from a heated checkerboard
     "radiometric": {"thermal0": {"celsius_per_count": ..., "celsius_offset": ..., ...}}}
                                 # optional: a thermal camera's counts -> °C, by sensor name
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from service.errors import CalibrationError
from service.fusion.thermal_model import ThermalModel

FORMAT = "fusewatch-calibration/1"
THERMAL_FIELDS = ("rotation_rad", "magnification", "h_px", "v_inf_px", "c_pxm")


@dataclass(frozen=True)
class Radiometric:
    """A thermal camera's linear response: °C = counts * celsius_per_count + celsius_offset."""

    celsius_per_count: float
    celsius_offset: float


@dataclass
class CalibrationFile:
    version: str
    thermal: ThermalModel | None
    path: str = ""
    doc: dict[str, Any] = field(default_factory=dict)
    radiometric: dict[str, Radiometric] = field(default_factory=dict)


def load_calibration(path: str | Path) -> CalibrationFile:
    """Read and check a calibration file; every problem is one line naming file and field."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CalibrationError(f"{p}: (file): no such file; run `fusewatch calibrate thermal`") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"{p}: (file): cannot read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{p}: (syntax): not JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise CalibrationError(f"{p}: (top level): expected an object")
    if doc.get("format") != FORMAT:
        raise CalibrationError(f"{p}: format: expected {FORMAT!r}, got {doc.get('format')!r}")
    version = doc.get("version")
    if not isinstance(version, str) or not version:
        raise CalibrationError(f"{p}: version: missing or not a string")
    model = None
    th = doc.get("thermal")
    if th is not None:
        if not isinstance(th, dict):
            raise CalibrationError(f"{p}: thermal: expected an object")
        for name in THERMAL_FIELDS:
            v = th.get(name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise CalibrationError(f"{p}: thermal.{name}: missing or not a finite number (got {v!r})")
        if th["magnification"] <= 0:
            raise CalibrationError(f"{p}: thermal.magnification: must be > 0 (got {th['magnification']!r})")
        for name in ("thermal_width", "thermal_height"):
            v = th.get(name, 320 if name == "thermal_width" else 240)
            if not isinstance(v, int) or v <= 0:
                raise CalibrationError(f"{p}: thermal.{name}: must be a positive integer (got {v!r})")
        model = ThermalModel.from_dict(th)
    return CalibrationFile(version=version, thermal=model, path=str(p), doc=doc, radiometric=_radiometric(p, doc))


def _radiometric(p: Path, doc: dict[str, Any]) -> dict[str, Radiometric]:
    section = doc.get("radiometric", {})
    if not isinstance(section, dict):
        raise CalibrationError(f"{p}: radiometric: expected an object of sensor name -> model")
    models = {}
    for sensor, entry in section.items():
        if not isinstance(entry, dict):
            raise CalibrationError(f"{p}: radiometric.{sensor}: expected an object")
        values = []
        for name in ("celsius_per_count", "celsius_offset"):
            v = entry.get(name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise CalibrationError(f"{p}: radiometric.{sensor}.{name}: missing or not a finite number (got {v!r})")
            values.append(float(v))
        if values[0] <= 0:
            raise CalibrationError(f"{p}: radiometric.{sensor}.celsius_per_count: must be > 0 (got {values[0]!r})")
        models[sensor] = Radiometric(values[0], values[1])
    return models


def write_calibration(path: str | Path, doc: dict[str, Any]) -> Path:
    """The whole file or none of it, after a kill or a power loss: written beside, flushed to the
    disk, renamed over the old one (atomic), and the rename itself flushed with the folder."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    with tmp.open("w", encoding="utf-8") as f:
        f.write(json.dumps(doc, indent=2) + "\n")
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(p)  # atomic: a worker never reads half a file
    folder = os.open(p.parent, os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)
    return p


def update_calibration(path: str | Path, rig: str, section: str, entry: dict[str, Any], key: str | None = None) -> Path:
    """Add or replace one calibration (``section``, or ``section.key``) in the file, keeping the
    others; the file is made when missing, and a broken one is an error, never replaced. Each
    update gets a new version, which the workers report with what they use."""
    p = Path(path)
    now = dt.datetime.now(dt.timezone.utc)
    doc: dict[str, Any] = load_calibration(p).doc if p.exists() else {
        "format": FORMAT, "version": "", "rig": rig, "sensors": {}, "created": now.isoformat()}
    if key is None:
        doc[section] = entry
    else:
        doc.setdefault(section, {})[key] = entry
    digest = hashlib.sha1(json.dumps(entry, sort_keys=True).encode()).hexdigest()[:4]
    doc["version"] = f"{now.strftime('%Y%m%dT%H%M%SZ')}-{section}-{digest}"
    return write_calibration(p, doc)
