"""The same radar steps with OpenRadar's DSP functions (pip package ``openradar``), for comparison.

Run by the bench's radar stage in a process of its own, with this environment's Python when
OpenRadar is installed here (`make` installs it with pip --no-deps: its package declares nothing;
it needs numpy's removed aliases np.complex/np.float/np.int, restored here), or another's:

    FUSEWATCH_OPENRADAR_PYTHON=/path/to/openradar-venv/bin/python fusewatch bench radar --json

Reads a cube [rx, chirps, samples] from the .npy given as argv[1]; prints one JSON line.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

for _name, _type in (("complex", complex), ("float", float), ("int", int)):
    setattr(np, _name, _type)

import mmwave.dsp as dsp  # noqa: E402
from mmwave.dsp.utils import Window  # noqa: E402


def chain(cube: np.ndarray, steer_az: np.ndarray) -> int:
    x = cube.transpose(1, 0, 2)  # OpenRadar: [chirps, rx, samples]
    r = dsp.range_processing(x, window_type_1d=Window.HANNING)[..., : x.shape[-1] // 2]
    r = dsp.clutter_removal(r, axis=0)
    det, _ = dsp.doppler_processing(r, num_tx_antennas=1, clutter_removal_enabled=False, window_type_2d=Window.HANNING)
    profile = det.mean(axis=1) if det.ndim == 2 else det
    hits = dsp.ca(profile, l_bound=0.0, guard_len=2, noise_len=8)
    bins = np.flatnonzero(hits)
    found = 0
    for b in bins:
        snap = r[:, :2, b].T  # the horizontal pair, chirps as snapshots
        dsp.aoa_capon(snap, steer_az)
        found += 1
    return found


def main() -> None:
    cube = np.load(sys.argv[1])
    _, steer = dsp.gen_steering_vec(75, 1, 2)
    for _ in range(30):
        chain(cube, steer)
    times = []
    for _ in range(500):
        t0 = time.perf_counter_ns()
        chain(cube, steer)
        times.append((time.perf_counter_ns() - t0) / 1e6)
    print(json.dumps({"p50_ms": float(np.percentile(times, 50)), "p99_ms": float(np.percentile(times, 99))}))


if __name__ == "__main__":
    main()
