"""Raw ADC recordings: interleaved int16 I/Q files with a JSON parameter file, replayed as RadarCube.

The parameter file (``<name>.json`` beside ``<name>.bin``) holds ``rx``, ``chirps``, ``samples``,
``carrier_hz``, ``bandwidth_hz``, ``sample_rate_hz``, ``chirp_duration_s``, ``chirp_period_s``,
optionally ``num_tx``, ``rx_positions_lambda`` and ``complex`` (true: I/Q pairs; false: real).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field

from schemas import RadarCube
from service.config.kinds import SensorSpec, driver, missing_file
from service.errors import DriverError
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

REQUIRED = ("rx", "chirps", "samples", "carrier_hz", "bandwidth_hz", "sample_rate_hz", "chirp_duration_s", "chirp_period_s")


@driver(sensor="radar")
class RadarCubeFile(SensorSpec):
    """ADC recordings: interleaved I/Q files with a parameter file, replayed as RadarCube."""

    kind: Literal["radar_cube_file"] = "radar_cube_file"
    path: str
    rate_hz: float = Field(10.0, gt=0)
    loop: bool = True

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return CubeFileStep(self)

    def problems(self) -> list[str]:
        found = [missing_file(self.path, "path", self.name),
                 missing_file(str(Path(self.path).with_suffix(".json")), "parameter file", self.name)]
        return [p for p in found if p]


def load(path: Path) -> tuple[np.ndarray, dict[str, Any]]:
    meta_path = path.with_suffix(".json")
    try:
        meta: dict[str, Any] = json.loads(meta_path.read_text())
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
    cubes = (raw[0::2] + 1j * raw[1::2]).astype(np.complex64) if meta.get("complex", True) else raw
    return cubes.reshape(frames, meta["rx"], meta["chirps"], meta["samples"]), meta


class CubeFileStep(Step):
    """One cube per tick, stamped with the time it is sent; at the end, again from the start or stop."""

    def __init__(self, spec: RadarCubeFile) -> None:
        super().__init__()
        self.spec, self.rate_hz = spec, spec.rate_hz
        self.key = spec.key
        self.outputs = spec.outputs()
        self.cubes, self.meta = load(Path(spec.path))
        n = self.meta["rx"] * self.meta.get("num_tx", 1)
        self.positions = self.meta.get("rx_positions_lambda") or [(0.5 * i, 0.0) for i in range(n)]
        self.index = 0

    def on_tick(self, tick: int, ctx: Context) -> list[Emit]:
        if self.index >= len(self.cubes):
            if not self.spec.loop:
                self.done = True  # played out: the process exits 0, and the supervisor leaves it finished
                return []
            self.index = 0
        m = self.meta
        cube = RadarCube(adc=self.cubes[self.index], carrier_hz=m["carrier_hz"], bandwidth_hz=m["bandwidth_hz"],
                         sample_rate_hz=m["sample_rate_hz"], chirp_duration_s=m["chirp_duration_s"],
                         chirp_period_s=m["chirp_period_s"], num_tx=m.get("num_tx", 1), rx_positions_lambda=self.positions)
        self.index += 1
        return [Emit(self.key, cube, ctx.now_ns, frame_id=self.spec.name)]
