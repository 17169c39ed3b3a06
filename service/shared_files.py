"""Where ../shared sits beside a clone: the papers, the real recordings and the reference model,
read from there at run time and never copied into the repository. One place, so the tools, the
benchmarks and the report agree on it."""

from __future__ import annotations

from pathlib import Path

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
DATA = SHARED / "data"
REFERENCE_MODEL = SHARED / "models" / "yolox_nano.onnx"
