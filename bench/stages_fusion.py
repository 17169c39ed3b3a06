"""Fusion: thermal -> RGB registration with the depth-dependent correction, and the unified image."""

from __future__ import annotations

import cv2

from bench.harness import register


def _frames():
    from drivers.sim.frames import make_cache, rgbd_frame, thermal_frame, thermal_message
    from drivers.sim.render import rgb_view, thermal_view
    from drivers.sim.scene import build_scene
    from schemas.messages import mm_to_m
    from service.config import SimScene

    scene = build_scene(SimScene())
    color, depth, _ = rgbd_frame(scene, make_cache(rgb_view(), scene, True, False), 3.0, 0)
    counts, _ = thermal_frame(scene, make_cache(thermal_view(), scene, False, True), 3.0, 0)
    return color, mm_to_m(depth), thermal_message(counts).celsius()


@register("fusion", iterations=1000)
def registration():
    """640x480 RGB-D + 320x240 thermal: per-pixel depth-corrected warp (the worker's Registrar.warp)."""
    from service.fusion.register import Registrar
    from service.fusion.thermal_model import SIM_RIG

    color, depth, thermal = _frames()
    reg = Registrar(SIM_RIG, (640, 480))
    full = Registrar(SIM_RIG, (640, 480), step=1)
    m = SIM_RIG.affine(3.0)

    def plain_warp_affine() -> float:
        import time

        t0 = time.perf_counter()
        for _ in range(200):
            cv2.warpAffine(thermal, m, (640, 480))
        return round((time.perf_counter() - t0) / 200 * 1000, 4)

    def full_res() -> float:
        import time

        t0 = time.perf_counter()
        for _ in range(200):
            full.warp(thermal, depth)
        return round((time.perf_counter() - t0) / 200 * 1000, 4)

    return (lambda: reg.warp(thermal, depth)), {"baseline_warpaffine_ms": plain_warp_affine, "step1_full_res_ms": full_res,
                                                "paper_ms": 20.0}


@register("unified", iterations=1000)
def unified_image():
    """The default unified image (0.3-weighted gray) from registered thermal."""
    from service.config.forms import parse_form
    from service.fusion.register import Registrar
    from service.fusion.thermal_model import SIM_RIG
    from service.fusion.unified import unify

    color, depth, thermal = _frames()
    reg = Registrar(SIM_RIG, (640, 480)).warp(thermal, depth)
    form = parse_form("gray:0.3")
    return (lambda: unify(form, color, reg, depth)), {"form": "gray:0.3"}
