"""Radar: ADC cube [4, 24, 64] to targets (FFTs, clutter removal, CFAR, angles, coordinates, DBSCAN)."""

from __future__ import annotations

import numpy as np

from bench.harness import register


@register("radar", iterations=2000)
def radar_chain():
    """The radar worker's RadarChain.process on a simulated cube of the default scene."""
    from drivers.sim.radar import cube_message
    from drivers.sim.radar_cube import ChirpParams, radar_cube
    from drivers.sim.scene import build_scene
    from service.config import SimScene
    from service.radar.chain import ChainConfig, RadarChain
    from service.radar.worker import cube_params

    p = ChirpParams()
    scene = build_scene(SimScene())
    msg = cube_message(radar_cube(scene, 2.2, p, np.random.default_rng(0)), p)
    chain = RadarChain(cube_params(msg), ChainConfig())
    adc = msg.adc

    def ffts_only() -> float:
        import time

        t0 = time.perf_counter()
        for _ in range(2000):
            chain.spectrum(adc)
        return round((time.perf_counter() - t0) / 2000 * 1000, 4)

    def openradar() -> object:
        """OpenRadar's DSP functions on the same cube, when an environment for it is given."""
        import importlib.util
        import json
        import os
        import subprocess
        import sys
        import tempfile
        from pathlib import Path

        py = os.environ.get("FUSEWATCH_OPENRADAR_PYTHON") or (sys.executable if importlib.util.find_spec("mmwave") else None)
        if not py:
            return "openradar is not installed (make installs it; or set FUSEWATCH_OPENRADAR_PYTHON to a python that has it)"
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "cube.npy"
            np.save(path, adc)
            r = subprocess.run([py, str(Path(__file__).with_name("openradar_peer.py")), str(path)],
                               capture_output=True, text=True, timeout=300)
        if r.returncode != 0:
            return f"openradar failed: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else r.returncode}"
        return json.loads(r.stdout)["p50_ms"]

    return (lambda: chain.process(adc)), {"ffts_only_ms": ffts_only, "targets": len(chain.process(adc).targets),
                                          "paper_ms": 4.0, "openradar_p50_ms": openradar}
