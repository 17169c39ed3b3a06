"""onnxruntime session options for the detector, each measured against the detector's own
settings on the same fused-size input: what each option buys (or costs) on this machine."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from bench.harness import register_measured
from service.shared_files import REFERENCE_MODEL

MODEL = REFERENCE_MODEL
RUNS = 60


def _p50(run: Any) -> float:
    for _ in range(8):
        run()
    times = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return round(float(np.median(times)) * 1000, 2)


@register_measured("onnx_options")
def onnx_options() -> dict[str, Any]:
    """p50 inference ms of YOLOX-Nano (416) per session option, beside the detector's settings."""
    import onnxruntime as ort

    if not MODEL.is_file():
        return {"stage": "onnx_options", "skipped": f"no model at {MODEL}"}
    from service.detect.detectors.onnx import OnnxDetector

    det = OnnxDetector(str(MODEL))
    blob, _ = det.preprocess(np.zeros((480, 640, 3), np.uint8))
    blob = blob.copy()

    def session(threads: int = 1, mode: Any = ort.ExecutionMode.ORT_SEQUENTIAL,
                level: Any = ort.GraphOptimizationLevel.ORT_ENABLE_ALL, arena: bool = True) -> Any:
        o = ort.SessionOptions()
        o.intra_op_num_threads, o.inter_op_num_threads = threads, 1
        o.execution_mode, o.graph_optimization_level, o.enable_cpu_mem_arena = mode, level, arena
        return ort.InferenceSession(str(MODEL), sess_options=o, providers=["CPUExecutionProvider"])

    def plain(s: Any) -> Any:
        return lambda: s.run(None, {det.input_name: blob})

    base = session()
    result: dict[str, Any] = {"stage": "onnx_options", "detector_as_configured_ms": _p50(lambda: det.infer(blob)),
                              "defaults_ms": _p50(plain(base))}
    for name, s in (("threads_2", session(threads=2)), ("parallel_mode", session(mode=ort.ExecutionMode.ORT_PARALLEL)),
                    ("optimisation_basic", session(level=ort.GraphOptimizationLevel.ORT_ENABLE_BASIC)),
                    ("optimisation_extended", session(level=ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED)),
                    ("no_memory_arena", session(arena=False))):
        result[f"{name}_ms"] = _p50(plain(s))
    binding = base.io_binding()
    binding.bind_cpu_input(det.input_name, blob)
    binding.bind_output(base.get_outputs()[0].name)
    result["io_binding_ms"] = _p50(lambda: base.run_with_iobinding(binding))
    return result
