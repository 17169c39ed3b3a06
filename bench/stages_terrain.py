"""Terrain: unwrapping a mirror image to a panorama, and the vegetation masks."""

from __future__ import annotations

import numpy as np

from bench.harness import register
from service.terrain.omni import ParabolicMirror
from service.terrain.panorama import circle_panorama


@register("omni_unwrap", iterations=500)
def omni_unwrap():
    """640x480 mirror image to the paper's 181x1760 panorama (precomputed fixed-point map)."""
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    pano = circle_panorama(ParabolicMirror((320.0, 240.0), 40.0, 230.0, 160.0), 181, 1760)

    def step():
        return pano.unwrap(image)

    return step, {"panorama": list(pano.shape)}


@register("terrain_trf", iterations=60, warmup=5)
def terrain_trf():
    """MNDVI + thermal regions + TRF on a simulated 181x1760 panorama pair (the terrain worker's segment)."""
    from service.evaluate.terrain import sim_pairs

    ((pair, analyzer),) = sim_pairs("omni", [100])

    def step():
        return analyzer.segment(pair.registered)

    return step, {"panorama": list(pair.vegetation.shape)}
