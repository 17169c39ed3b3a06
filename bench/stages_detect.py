"""Detection worker: its cost per frame beyond the model's inference, with 10 people in view."""

from __future__ import annotations

import time

from bench.harness import register


def _ten_people_frames(n: int) -> list[tuple[int, bytes]]:
    """(capture stamp, the fused frame as the wire carries it): encoded once here, as the fusion
    worker does, so the worker's time is what it spends itself (decoding, not encoding, 3.7 MB)."""
    from schemas import Header, encode
    from service.config import SimScene
    from service.evaluate.sim_run import SimChain

    return [(f.stamp_ns, encode(f.fused, Header(robot="test", source="fusion", stamp_ns=f.stamp_ns)))
            for f in SimChain(SimScene(people=10, seed=3)).frames(n)]


def _node(detect):
    """The detection step on a test node: each frame through the codec and the step's core, as
    the worker's runner hands it over."""
    from service.runtime.testnode import TestNode

    return TestNode(detect, name="detect")


def _people(node, f: tuple[int, bytes], offset_ns: int):
    """The detection step on one simulated frame's bytes; later loops shifted in time."""
    from service import keys

    stamp_ns, payload = f
    node.now_s = (stamp_ns + offset_ns) / 1e9
    received = memoryview(payload).tobytes()  # the copy the worker makes of what it receives (to_bytes)
    return node.feed_payload(keys.fused("rgbd0"), received, stamp_ns + offset_ns)[0].body


@register("detect", iterations=300)
def detect_thermal():
    """Thermal detector + attributes + tracking + People message (no model), 10 people."""
    from schemas import Header, encode
    from service.evaluate.sim_run import detect_step

    frames = _ten_people_frames(60)
    detect = _node(detect_step())
    state = {"i": 0, "people": 0}

    def step():
        f = frames[state["i"] % len(frames)]
        state["i"] += 1
        people = _people(detect, f, 2_000_000_000 * (state["i"] // len(frames)))
        state["people"] += len(people.people)
        return encode(people, Header())

    return step, {"people_per_frame": lambda: round(state["people"] / max(state["i"], 1), 2)}


def _timed_inference(det):
    """The detector's inference wrapped to add up its own time: {"infer": seconds so far}."""
    infer = det.infer
    spent = {"infer": 0.0}

    def timed_infer(blob):
        t0 = time.perf_counter()
        out = infer(blob)
        spent["infer"] += time.perf_counter() - t0
        return out

    det.infer = timed_infer
    return spent


@register("detect_onnx_overhead", iterations=120)
def detect_onnx_overhead():
    """ONNX detector path: the worker's time per frame minus the model's own inference time."""
    from schemas import Header, encode
    from service.evaluate.sim_run import detect_step
    from service.shared_files import REFERENCE_MODEL

    model = REFERENCE_MODEL
    if not model.is_file():
        return (lambda: None), {"skipped": f"no model at {model}"}
    frames = _ten_people_frames(30)
    worker = detect_step(detector="onnx", model=str(model))
    detect = _node(worker)
    spent = _timed_inference(worker.pipeline.rgb.impl)  # type: ignore[union-attr]
    state = {"i": 0}

    def step():
        f = frames[state["i"] % len(frames)]
        state["i"] += 1
        before = spent["infer"]
        t0 = time.perf_counter()
        people = _people(detect, f, 2_000_000_000 * (state["i"] // len(frames)))
        encode(people, Header())
        # the inference's own time taken out, so the harness times only the overhead
        return (time.perf_counter() - t0) - (spent["infer"] - before)

    overheads: list[float] = []

    def measured():
        overheads.append(step())

    def inference_ms() -> float:
        return round(spent["infer"] / max(state["i"], 1) * 1000, 3)

    def overhead_p50_ms() -> float:
        import numpy as np

        return round(float(np.percentile(overheads, 50)) * 1000, 3) if overheads else float("nan")

    return measured, {"inference_ms": inference_ms, "overhead_p50_ms": overhead_p50_ms,
                      "note": "p50_ms includes inference; overhead_p50_ms is the worker's own cost"}
