"""Raw ADC recordings: interleaved int16 I/Q files with a JSON parameter file, replayed as RadarCube.

The parameter file (``<name>.json`` beside ``<name>.bin``) holds ``rx``, ``chirps``, ``samples``,
``carrier_hz``, ``bandwidth_hz``, ``sample_rate_hz``, ``chirp_duration_s``, ``chirp_period_s``,
optionally ``num_tx``, ``rx_positions_lambda`` and ``complex`` (true: I/Q pairs; false: real).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from schemas import RadarCube
from service import keys
from service.config.sensors import RadarCubeFile
from service.errors import DriverError
from service.node import Node

REQUIRED = ("rx", "chirps", "samples", "carrier_hz", "bandwidth_hz", "sample_rate_hz", "chirp_duration_s", "chirp_period_s")


def load(path: Path) -> tuple[np.ndarray, dict]:
    meta_path = path.with_suffix(".json")
    try:
        meta = json.loads(meta_path.read_text())
    except FileNotFoundError:
        raise DriverError(f"{meta_path}: (file): no such parameter file beside {path.name}") from None
    missing = [k for k in REQUIRED if k not in meta]
    if missing:
        raise DriverError(f"{meta_path}: {missing[0]}: missing (needs {', '.join(REQUIRED)})")
    raw = np.fromfile(path, "<i2").astype(np.float32)
    per = meta["rx"] * meta["chirps"] * meta["samples"] * (2 if meta.get("complex", True) else 1)
    frames = raw.size // per
    if frames == 0:
        raise DriverError(f"{path}: holds {raw.size} values, less than one frame of {per}")
    raw = raw[: frames * per]
    if meta.get("complex", True):
        cubes = (raw[0::2] + 1j * raw[1::2]).astype(np.complex64)
    else:
        cubes = raw
    return cubes.reshape(frames, meta["rx"], meta["chirps"], meta["samples"]), meta


def run(node: Node, spec: RadarCubeFile) -> None:
    cubes, meta = load(Path(spec.path))
    pub = node.bus.publisher(keys.raw("radar", spec.name), RadarCube)
    positions = meta.get("rx_positions_lambda") or [(0.5 * i, 0.0) for i in range(meta["rx"] * meta.get("num_tx", 1))]
    i = 0
    while not node.stop.wait(1.0 / spec.rate_hz):
        if i >= len(cubes):
            if not spec.loop:
                break
            i = 0
        pub.put(RadarCube(adc=cubes[i], carrier_hz=meta["carrier_hz"], bandwidth_hz=meta["bandwidth_hz"],
                          sample_rate_hz=meta["sample_rate_hz"], chirp_duration_s=meta["chirp_duration_s"],
                          chirp_period_s=meta["chirp_period_s"], num_tx=meta.get("num_tx", 1),
                          rx_positions_lambda=positions), time.time_ns(), frame_id=spec.name)
        i += 1
    node.stop.wait()
