"""``fusewatch model quantize IN.onnx OUT.onnx``: an INT8 detector from onnxruntime's static
quantisation (or ``--format fp16`` for a GPU), calibrated on frames it is not scored on (simulator
colour frames and the LLVIP pairs without annotations), then scored beside the FP32 model on the
annotated LLVIP pairs and the COCO person photos: F1 and AP50 on each, and inference time. A model
that loses more than 0.02 F1 on either is said to, in one line: keep the FP32 model.

Two parts of a YOLOX stay in float (docs/PERFORMANCE.md, "INT8 that keeps its accuracy"): the stem's
first convolutions, whose activations on dark images use a sliver of the range calibrated on bright
ones (quantised, LLVIP's night frames lost every person: F1 0.014), and the head's tail after its
last convolutions (the sigmoids and the concatenation of boxes with scores, which share one scale
when quantised)."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from service.errors import FusewatchError
from service.shared_files import DATA

LOSS_LIMIT_F1 = 0.02
FLOAT_STEM_CONVS = 3  # measured: 2 lose LLVIP (F1 0.32), 3 keep it (0.72 against FP32's 0.68)


def calibration_images(frames: int, seed: int = 0) -> Iterator[np.ndarray]:
    """Half simulator colour frames (the default scene, several seeds), half real visible and
    thermal frames from the LLVIP pairs that carry no annotations (never scored)."""
    from service.config import SimScene
    from service.evaluate.sim_run import SimChain

    real = sorted((DATA / "llvip_visible_thermal" / "unannotated_pairs").glob("*/*.jpg"))
    n_real = min(len(real), frames // 2)
    for path in real[:n_real]:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is not None:
            yield img
    sim = frames - n_real
    per_seed = max(sim // 4, 1)
    for s in range(4):
        chain = SimChain(SimScene(seed=seed + s))
        for k, f in enumerate(chain.frames(per_seed * 7)):
            if k % 7 == 0:
                yield f.fused.color


class _Reader:
    """onnxruntime's CalibrationDataReader: the detector's own preprocessing of each image."""

    def __init__(self, model: str, images: Iterator[np.ndarray]) -> None:
        from service.detect.detectors.onnx import OnnxDetector

        self.det = OnnxDetector(model)
        self.images = images
        self.count = 0

    def get_next(self) -> dict[str, np.ndarray] | None:
        img = next(self.images, None)
        if img is None:
            return None
        self.count += 1
        blob, _ = self.det.preprocess(img)
        return {self.det.input_name: blob.copy()}


PER_CHANNEL_OPSET = 13  # DequantizeLinear takes a per-channel axis from opset 13


def float_nodes(model: Any, stem_convs: int) -> list[str]:
    """The nodes kept in float: every node before the graph's ``stem_convs + 1``-th convolution (in
    its topological order), and every node between the output and the last convolutions."""
    stem: list[str] = []
    convs = 0
    for node in model.graph.node:
        convs += node.op_type == "Conv"
        if convs > stem_convs:
            break
        stem.append(node.name)
    producer = {out: node for node in model.graph.node for out in node.output}
    tail: set[str] = set()
    todo = [o.name for o in model.graph.output]
    while todo:
        node = producer.get(todo.pop())
        if node is not None and node.op_type != "Conv" and node.name not in tail:
            tail.add(node.name)
            todo.extend(node.input)
    return stem + sorted(tail)


def quantize(src: str, dst: str, frames: int, per_channel: bool, stem_convs: int = FLOAT_STEM_CONVS) -> int:
    """Shape inference (onnxruntime's pre-processing), the opset raised to 13 when per-channel
    scales need it, then static QDQ quantisation calibrated by min/max on ``frames`` images, the
    stem and the head's tail left in float. (Percentile calibration scored the same on 28 frames and
    needs onnxruntime to hold every activation of every frame: killed for memory at 200.)"""
    import tempfile

    onnx = _onnx()
    from onnx import version_converter
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    with tempfile.TemporaryDirectory() as tmp:
        pre = str(Path(tmp) / "pre.onnx")
        quant_pre_process(src, pre, skip_symbolic_shape=True)
        model = onnx.load(pre)
        if per_channel and model.opset_import[0].version < PER_CHANNEL_OPSET:
            model = version_converter.convert_version(model, PER_CHANNEL_OPSET)
            onnx.save(model, pre)
        reader = _Reader(src, calibration_images(frames))
        quantize_static(pre, dst, reader, quant_format=QuantFormat.QDQ, per_channel=per_channel,
                        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, calibrate_method=CalibrationMethod.MinMax,
                        nodes_to_exclude=float_nodes(model, stem_convs))
    return reader.count


def to_fp16(src: str, dst: str) -> None:
    """Weights and activations in half precision, inputs and outputs kept float32 so the detector's
    code is unchanged (onnxruntime's own converter)."""
    onnx = _onnx()
    from onnxruntime.transformers.float16 import convert_float_to_float16

    onnx.save(convert_float_to_float16(onnx.load(src), keep_io_types=True), dst)


def _onnx() -> Any:
    import importlib
    import importlib.util

    if importlib.util.find_spec("onnx") is None:
        raise FusewatchError("fusewatch model quantize needs the Python module 'onnx': pip install 'fusewatch[quantize]'")
    return importlib.import_module("onnx")


def compare(model: str) -> dict[str, float]:
    """F1 / AP50 of a model on the annotated LLVIP pairs (visible) and the COCO person photos, and
    its inference time (p50 ms, one thread)."""
    from service.detect.detectors.onnx import OnnxDetector
    from service.evaluate.dataset import LOW_SCORE, coco_samples, samples, score

    det = OnnxDetector(model, score_threshold=LOW_SCORE)
    out: dict[str, float] = {}
    for name, data in (("llvip", samples(DATA / "llvip_visible_thermal" / "annotated_pairs")),
                       ("coco", coco_samples(DATA / "coco_person_subset"))):
        use = [s for s in data if s.visible is not None]
        if not use:
            continue
        dets = [det.detect(np.asarray(cv2.imread(str(s.visible), cv2.IMREAD_COLOR))) for s in use]
        pr = score(dets, [s.boxes for s in use])
        out[f"{name}_f1"], out[f"{name}_ap50"], out[f"{name}_images"] = round(pr.f1, 4), round(pr.ap, 4), len(use)
    blob, _ = det.preprocess(np.zeros((480, 640, 3), np.uint8))
    for _ in range(5):
        det.infer(blob)
    times = []
    for _ in range(40):
        t0 = time.perf_counter()
        det.infer(blob)
        times.append(time.perf_counter() - t0)
    out["inference_p50_ms"] = round(float(np.median(times)) * 1000, 2)
    return out


def convert(args: argparse.Namespace) -> int:
    """The model in the asked format; the calibration frames used (none for fp16)."""
    if args.format == "fp16":
        to_fp16(args.input, args.output)
        return 0
    return quantize(args.input, args.output, args.frames, args.per_channel, args.float_stem)


def cmd_quantize(args: argparse.Namespace) -> int:
    if not Path(args.input).is_file():
        raise FusewatchError(f"{args.input}: no such model")
    t0 = time.perf_counter()
    used = convert(args)
    took = time.perf_counter() - t0
    fmt, name = args.format, args.format.upper()
    fp32, low = compare(args.input), compare(args.output)
    losses = {k: round(fp32[k] - low[k], 4) for k in fp32 if k.endswith("_f1") and k in low}
    verdict = ("within" if all(v <= LOSS_LIMIT_F1 for v in losses.values()) else "LOSES MORE THAN") + \
        f" {LOSS_LIMIT_F1} F1 against FP32"
    result = {"input": args.input, "output": args.output, "format": fmt, "calibration_frames": used,
              "float_stem_convs": args.float_stem, "quantize_s": round(took, 1),
              "fp32": fp32, fmt: low, "f1_loss": losses,
              "speedup": round(fp32["inference_p50_ms"] / max(low["inference_p50_ms"], 1e-6), 2), "verdict": verdict}
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"wrote {args.output} ({used} calibration frames, {took:.0f} s)")
    for k in ("llvip_f1", "llvip_ap50", "coco_f1", "coco_ap50", "inference_p50_ms"):
        if k in fp32 and k in low:
            print(f"  {k:<18} FP32 {fp32[k]:>8}   {name} {low[k]:>8}")
    print(f"{name} {verdict}: " + ("it can replace the FP32 model" if verdict.startswith("within")
                                   else "keep the FP32 model in [workers.detect] model"))
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("model", help="detector models: quantize")
    msub = p.add_subparsers(dest="model_command", required=True)
    q = msub.add_parser("quantize", help="INT8 static quantisation (or FP16), scored beside the FP32 model")
    q.add_argument("input")
    q.add_argument("output")
    q.add_argument("--format", choices=("int8", "fp16"), default="int8",
                   help="int8 for a CPU (Pi), fp16 for a GPU (Jetson)")
    q.add_argument("--frames", type=int, default=200, help="calibration frames (half simulator, half real)")
    q.add_argument("--float-stem", type=int, default=FLOAT_STEM_CONVS, metavar="N",
                   help=f"the first N convolutions kept in float (default {FLOAT_STEM_CONVS}; 0 quantises all)")
    q.add_argument("--per-tensor", dest="per_channel", action="store_false",
                   help="one weight scale per tensor (default: per output channel, which YOLOX needs)")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_quantize)
