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


@register("omni_people", iterations=20, warmup=2)
def omni_people():
    """YOLOX-Nano on a 181x1760 simulated panorama: tiles around it, two stacked per inference
    (beside: one tile per inference, as a plain tiling does)."""
    import time

    from service.detect.detectors.onnx import OnnxDetector
    from service.detect.detectors.panorama_tiles import OVERLAP, TILE_ASPECT, detect_panorama
    from service.evaluate.terrain import sim_pairs
    from service.shared_files import REFERENCE_MODEL

    model = REFERENCE_MODEL
    if not model.is_file():
        return (lambda: None), {"skipped": f"no model at {model}"}
    ((pair, _),) = sim_pairs("omni", [100])
    image = pair.registered.bgr
    det = OnnxDetector(str(model), 416, 0.3)
    h, w = image.shape[:2]
    tile = int(TILE_ASPECT * h)
    ring = np.concatenate([image, image[:, :tile]], axis=1)
    starts = range(0, w, int(tile * (1 - OVERLAP)))
    for _ in range(2):
        [det.detect(ring[:, x0:x0 + tile]) for x0 in starts]
    t0 = time.perf_counter()
    for _ in range(10):
        [det.detect(ring[:, x0:x0 + tile]) for x0 in starts]
    single_ms = (time.perf_counter() - t0) / 10 * 1000

    def step():
        return detect_panorama(det.detect, image)

    return step, {"one_tile_per_inference_ms": round(single_ms, 2), "tiles": len(starts)}
