"""Codec: encode + decode of the messages that cross Zenoh most."""

from __future__ import annotations

import numpy as np

from bench.harness import register
from schemas import Header, RGBDFrame, decode, encode
from schemas.messages import Intrinsics


@register("codec", iterations=500)
def rgbd_roundtrip():
    """RGBDFrame 640x480 encode + decode (zero-copy arrays)."""
    rng = np.random.default_rng(0)
    frame = RGBDFrame(color=rng.integers(0, 255, (480, 640, 3), dtype=np.uint8),
                      depth=rng.integers(0, 5000, (480, 640), dtype=np.uint16),
                      intrinsics=Intrinsics(fx=400, fy=400, cx=320, cy=240))
    header = Header(robot="bench", stamp_ns=1)

    def step():
        return decode(encode(frame, header), RGBDFrame)

    return step, {"bytes": len(encode(frame, header))}
