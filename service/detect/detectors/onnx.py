"""ONNX Runtime person detector for YOLOX (raw grid output), YOLOv5 and YOLOv8 exports.

The layout is found from the model's output shape once, at construction:

- YOLOX raw: [1, A, 5 + C] with A = sum((S / s)^2) over strides 8, 16, 32 (one anchor per cell);
  boxes are grid offsets and log sizes (decoded here).
- YOLOv5: [1, 3 A, 5 + C], boxes already in input pixels (cx, cy, w, h), objectness, classes.
- YOLOv8: [1, 4 + C, A], boxes in input pixels, class scores, no objectness.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from service.detect.detectors.detections import Detections
from service.detect.measurement.boxes import clip_boxes, nms
from service.errors import ConfigError

STRIDES = (8, 16, 32)
PERSON = 0


def letterbox_blob(image: np.ndarray, size: int, rgb01: bool, out: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """The network input [1, 3, size, size] float32: the image resized keeping its aspect, top-left
    on a 114-grey square (as YOLOX was trained), planar. Raw 0..255 BGR, or 0..1 RGB (Ultralytics).

    ``out`` (a blob this returned for an image of the same size) is reused: the grey padding
    is already there, only the picture is redrawn.
    """
    h, w = image.shape[:2]
    r = min(size / h, size / w)
    nh, nw = int(round(h * r)), int(round(w * r))
    scale = 1 / 255.0 if rgb01 else 1.0
    if out is None or out.shape != (1, 3, size, size):
        out = np.full((1, 3, size, size), 114 * scale, np.float32)
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    planes = cv2.split(cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR))
    for c, plane in enumerate(planes[::-1] if rgb01 else planes):
        dst = out[0, c, :nh, :nw]
        np.copyto(dst, plane, casting="unsafe")  # uint8 -> float32, straight into the blob
        if rgb01:
            dst *= scale
    return out, r


class OnnxDetector:
    """Person detector over an ONNX model. The session is created once.

    Parameters
    ----------
    model_path: ONNX file (YOLOX raw, YOLOv5 or YOLOv8 export).
    input_size: square network input (pixels); read from the model when it is fixed.
    score_threshold: minimum person score kept.
    nms_iou: IoU above which a lower-scored box is suppressed.
    threads: intra-op threads for onnxruntime.
    """

    def __init__(self, model_path: str | Path, input_size: int = 416, score_threshold: float = 0.3,
                 nms_iou: float = 0.45, threads: int = 1, providers: list[str] | None = None) -> None:
        import onnxruntime as ort

        path = Path(model_path)
        if not path.is_file():
            raise ConfigError([f"{path}: (model): no such file; give a YOLOX, YOLOv5 or YOLOv8 ONNX export"])
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        # Threads that spin between runs take the CPU from the processes that feed the detector
        # (measured with 2 threads: capture -> people p50 59-64 ms spinning, 30-33 ms not).
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        wanted = providers or ["CPUExecutionProvider"]
        here = set(ort.get_available_providers())
        usable = [p for p in wanted if p in here] or ["CPUExecutionProvider"]
        missing = [p for p in wanted if p not in here]
        try:
            self.session = ort.InferenceSession(str(path), sess_options=opts, providers=usable)
        except Exception as exc:
            raise ConfigError([f"{path}: (model): onnxruntime cannot load it: {exc}"]) from None
        running = self.session.get_providers()
        self.provider = running[0] if running else "CPUExecutionProvider"
        # what runs, and why not what was asked for: for health (a Jetson without its TensorRT build)
        self.provider_note = "" if not missing else (
            f"{', '.join(missing)} not in this onnxruntime (it has {', '.join(sorted(here))}): running on {self.provider}")
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        shape = inp.shape
        self.input_size = int(shape[2]) if isinstance(shape[2], int) else input_size
        self.score_threshold, self.nms_iou = score_threshold, nms_iou
        out_shape = self.session.get_outputs()[0].shape
        self.layout = self._layout(out_shape, path)
        if self.layout == "yolox":
            self._grid, self._stride = self._yolox_grid(self.input_size)
        # YOLOX takes raw 0..255 BGR; the Ultralytics exports take 0..1 RGB.
        self.rgb01 = self.layout in ("yolov5", "yolov8")
        self._blob: np.ndarray | None = None
        self._blob_for: tuple[int, int] | None = None  # the image size the blob was drawn for

    def _layout(self, shape: list[object], path: Path) -> str:
        cells = sum((self.input_size // s) ** 2 for s in STRIDES)
        dims = [d for d in shape if isinstance(d, int)]
        if len(shape) == 3 and isinstance(shape[1], int) and isinstance(shape[2], int):
            a, b = int(shape[1]), int(shape[2])
            if a == cells and b >= 6:
                return "yolox"
            if a == 3 * cells and b >= 6:
                return "yolov5"
            if b == cells and a >= 5:
                return "yolov8"
        raise ConfigError([f"{path}: (model): output shape {shape} is not a YOLOX, YOLOv5 or YOLOv8 layout "
                           f"for input {self.input_size} (dims {dims})"])

    @staticmethod
    def _yolox_grid(size: int) -> tuple[np.ndarray, np.ndarray]:
        grids, strides = [], []
        for s in STRIDES:
            n = size // s
            gy, gx = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
            grids.append(np.stack([gx.ravel(), gy.ravel()], axis=1))
            strides.append(np.full((n * n, 1), s))
        return np.concatenate(grids).astype(np.float32), np.concatenate(strides).astype(np.float32)

    def preprocess(self, image: np.ndarray) -> tuple[np.ndarray, float]:
        reuse = self._blob if self._blob_for == image.shape[:2] else None
        self._blob, r = letterbox_blob(image, self.input_size, self.rgb01, reuse)
        self._blob_for = image.shape[:2]
        return self._blob, r

    def infer(self, blob: np.ndarray) -> np.ndarray:
        result: np.ndarray = self.session.run(None, {self.input_name: blob})[0]
        return result

    def decode(self, raw: np.ndarray, ratio: float, width: int, height: int) -> Detections:
        out = raw[0]
        if self.layout == "yolov8":
            out = out.T
            scores = out[:, 4 + PERSON]
            keep = scores >= self.score_threshold
            xywh = out[keep, :4]
            scores = scores[keep]
        else:
            scores = out[:, 4] * out[:, 5 + PERSON]
            keep = scores >= self.score_threshold
            sel = out[keep]
            scores = scores[keep]
            if self.layout == "yolox":
                g, s = self._grid[keep], self._stride[keep]
                xy = (sel[:, :2] + g) * s
                wh = np.exp(np.minimum(sel[:, 2:4], 10.0)) * s
                xywh = np.concatenate([xy, wh], axis=1)
            else:
                xywh = sel[:, :4]
        if scores.size == 0:
            return Detections.empty()
        boxes = np.concatenate([xywh[:, :2] - xywh[:, 2:] / 2, xywh[:, 2:]], axis=1) / ratio
        boxes = clip_boxes(boxes, width, height)
        idx = nms(boxes, scores, self.nms_iou)
        return Detections(boxes[idx], scores[idx].astype(float))

    def detect(self, image: np.ndarray) -> Detections:
        h, w = image.shape[:2]
        blob, r = self.preprocess(image)
        return self.decode(self.infer(blob), r, w, h)
