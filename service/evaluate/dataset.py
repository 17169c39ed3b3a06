"""Detection on labelled image pairs (VOC annotations): inputs, detections, precision/recall/F1/AP."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from service.config.forms import Form, parse_form
from service.detect.detectors.detections import Detections, ImageDetector
from service.detect.detectors.late_fusion import MATCH_IOU, merge
from service.detect.detectors.tta import fuse_boxes
from service.detect.measurement.boxes import iou_matrix, nms

LOW_SCORE = 0.05  # keep low-score boxes for AP; F1 is taken at the operating threshold
OPERATING = 0.3


@dataclass
class Sample:
    name: str
    visible: Path | None
    infrared: Path | None
    boxes: np.ndarray  # [N, 4] xywh


def read_voc(path: Path) -> np.ndarray:
    root = ET.parse(path).getroot()
    out = []
    for obj in root.iter("object"):
        if (obj.findtext("name") or "").strip().lower() != "person":
            continue
        b = obj.find("bndbox")
        if b is None:
            raise ValueError(f"{path}: an object has no bndbox")
        x0, y0, x1, y1 = (float(b.findtext(k) or "nan") for k in ("xmin", "ymin", "xmax", "ymax"))
        out.append((x0, y0, x1 - x0, y1 - y0))
    return np.asarray(out, float).reshape(-1, 4)


def samples(root: Path) -> list[Sample]:
    """Annotated samples under root (or its */ subfolders): Annotations/ + visible/ and/or infrared/."""
    out = []
    for base in [root, *sorted(p for p in root.iterdir() if p.is_dir())]:
        ann = base / "Annotations"
        if not ann.is_dir():
            continue
        for xml in sorted(ann.glob("*.xml")):
            vis, ir = base / "visible" / f"{xml.stem}.jpg", base / "infrared" / f"{xml.stem}.jpg"
            out.append(Sample(xml.stem, vis if vis.exists() else None, ir if ir.exists() else None, read_voc(xml)))
    return out


def coco_samples(root: Path) -> list[Sample]:
    """Person boxes of a COCO-format folder: annotations/*.json over images/ (visible only)."""
    import json

    out = []
    for ann in sorted((root / "annotations").glob("*.json")):
        doc = json.loads(ann.read_text())
        boxes: dict[int, list[list[float]]] = {}
        for a in doc.get("annotations", []):
            if a.get("category_id") == 1:
                boxes.setdefault(int(a["image_id"]), []).append([float(v) for v in a["bbox"]])
        for img in doc.get("images", []):
            path = root / "images" / img["file_name"]
            if path.is_file():
                out.append(Sample(path.stem, path, None, np.asarray(boxes.get(int(img["id"]), []), float).reshape(-1, 4)))
    return out


def normalise_thermal(gray: np.ndarray) -> np.ndarray:
    """Thermal contrast normalisation: local histogram equalisation lifts people out of a flat night scene."""
    return cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(gray)


def unify_u8(form: Form, color: np.ndarray, thermal: np.ndarray) -> np.ndarray:
    """The paper's unified images from 8-bit display thermal (datasets carry no temperatures)."""
    if form.kind == "gray":
        return cv2.addWeighted(cv2.cvtColor(color, cv2.COLOR_BGR2GRAY), 1 - form.weight, thermal, form.weight, 0)
    if form.kind == "color":
        return cv2.addWeighted(color, 1 - form.weight, cv2.cvtColor(thermal, cv2.COLOR_GRAY2BGR), form.weight, 0)
    if form.kind == "rgb":
        return color
    if form.kind == "thermal":
        return thermal if form.grayscale else cv2.applyColorMap(thermal, cv2.COLORMAP_INFERNO)
    if form.kind in ("rgbt", "rgbdt"):
        if form.kind == "rgbt":
            out = color.copy()
            out[:, :, 2] = thermal
        else:  # the datasets carry no depth: that channel stays empty
            g = cv2.cvtColor(color, cv2.COLOR_BGR2GRAY)
            out = cv2.merge([g, np.zeros_like(g), thermal])
        return cv2.cvtColor(out, cv2.COLOR_BGR2GRAY) if form.grayscale else out
    raise ValueError(f"form {form} has no image here (datasets have no depth)")


def detect_tiled(detector: ImageDetector, image: np.ndarray, tiles: int = 2, overlap: float = 0.2) -> Detections:
    """The whole image and a grid of overlapping tiles, merged by NMS: small people get more pixels."""
    h, w = image.shape[:2]
    parts = [detector.detect(image)]
    if tiles > 1:
        tw, th = int(w / tiles * (1 + overlap)), int(h / tiles * (1 + overlap))
        for i in range(tiles):
            for j in range(tiles):
                x0 = min(int(i * w / tiles - overlap * w / tiles / 2), w - tw) if i else 0
                y0 = min(int(j * h / tiles - overlap * h / tiles / 2), h - th) if j else 0
                d = detector.detect(image[y0 : y0 + th, x0 : x0 + tw])
                if len(d):
                    parts.append(Detections(d.boxes + np.array([x0, y0, 0, 0]), d.scores))
    boxes = np.concatenate([p.boxes for p in parts]).reshape(-1, 4)
    scores = np.concatenate([p.scores for p in parts])
    if not scores.size:
        return Detections.empty()
    keep = nms(boxes, scores, 0.5)
    return Detections(boxes[keep], scores[keep])


def run_input(detector: ImageDetector, mode: str, visible: np.ndarray | None, infrared: np.ndarray | None,
              tiles: int = 1) -> Detections:
    """Detections for one input form: rgb, thermal, fused:FORM, or late (RGB and thermal merged)."""
    if mode == "rgb":
        if visible is None:
            raise ValueError("input rgb needs the visible image")
        return detect_tiled(detector, visible, tiles)
    if infrared is None:
        raise ValueError(f"input {mode} needs the infrared image")
    thermal = normalise_thermal(cv2.cvtColor(infrared, cv2.COLOR_BGR2GRAY))
    if mode == "thermal":
        return detect_tiled(detector, cv2.cvtColor(thermal, cv2.COLOR_GRAY2BGR), tiles)
    if visible is None:
        raise ValueError(f"input {mode} needs the visible image")
    if mode.startswith("fused"):
        form = parse_form(mode.split(":", 1)[1] if ":" in mode else "gray:0.3")
        img = unify_u8(form, visible, thermal)
        return detect_tiled(detector, img if img.ndim == 3 else cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), tiles)
    if mode == "late" or mode.startswith("late:"):
        # Three views of one scene vote: RGB, thermal, and the 0.3-gray unified image. Boxes that
        # match are one person with the probabilistic OR of their scores, the rest keep theirs;
        # or (late:wbf) weighted box fusion, where a view that missed someone votes zero.
        rgb = detect_tiled(detector, visible, tiles)
        th = detect_tiled(detector, cv2.cvtColor(thermal, cv2.COLOR_GRAY2BGR), tiles)
        uni = detect_tiled(detector, cv2.cvtColor(unify_u8(parse_form("gray:0.3"), visible, thermal), cv2.COLOR_GRAY2BGR),
                           tiles)
        if mode == "late:wbf":
            return fuse_boxes([th, rgb, uni])
        iou = float(mode.split("=", 1)[1]) if mode.startswith("late:iou=") else MATCH_IOU
        return _merge_nms(_merge_nms(th, rgb, iou), uni, iou)
    raise ValueError(f"unknown input {mode!r}; use rgb, thermal, fused, fused:FORM, late, late:iou=X or late:wbf")


def _merge_nms(a: Detections, b: Detections, iou: float = MATCH_IOU) -> Detections:
    merged = merge(a, b, ("a", "b"), iou=iou)
    if not merged:
        return Detections.empty()
    boxes = np.array([m[0] for m in merged])
    scores = np.array([m[1] for m in merged])
    keep = nms(boxes, scores, 0.5)  # near-duplicates that did not pair up
    return Detections(boxes[keep], scores[keep])


@dataclass
class PR:
    precision: float
    recall: float
    f1: float
    ap: float
    boxes: int
    curve: list[tuple[float, float]] = field(default_factory=list)  # (recall, precision) down the scores, ≤ 50 points


def score(dets: list[Detections], truths: list[np.ndarray], iou: float = 0.5, threshold: float = OPERATING) -> PR:
    """Precision, recall and F1 at ``threshold``; AP at IoU 0.5 over all scores (VOC, all-point)."""
    recs = []
    n_true = sum(len(t) for t in truths)
    for d, t in zip(dets, truths):
        order = np.argsort(-d.scores)
        used = np.zeros(len(t), bool)
        ov = iou_matrix(d.boxes[order], t) if len(t) and len(d) else np.zeros((len(d), len(t)))
        for k, i in enumerate(order):
            j = int(np.argmax(ov[k])) if len(t) else -1
            hit = j >= 0 and ov[k, j] >= iou and not used[j]
            if hit:
                used[j] = True
            recs.append((float(d.scores[i]), hit))
    recs.sort(key=lambda r: -r[0])
    tp = np.cumsum([h for _, h in recs]) if recs else np.zeros(0)
    fp = np.cumsum([not h for _, h in recs]) if recs else np.zeros(0)
    rec_curve = tp / max(n_true, 1)
    prec_curve = tp / np.maximum(tp + fp, 1)
    ap = 0.0
    if recs:
        mrec = np.concatenate([[0], rec_curve, [1]])
        mpre = np.concatenate([[0], prec_curve, [0]])
        mpre = np.maximum.accumulate(mpre[::-1])[::-1]
        idx = np.flatnonzero(mrec[1:] != mrec[:-1])
        ap = float(np.sum((mrec[idx + 1] - mrec[idx]) * mpre[idx + 1]))
    at = [(s, h) for s, h in recs if s >= threshold]
    tp_t = sum(h for _, h in at)
    p = tp_t / max(len(at), 1)
    r = tp_t / max(n_true, 1)
    pick = np.unique(np.linspace(0, len(recs) - 1, min(len(recs), 50)).astype(int)) if recs else np.zeros(0, int)
    curve = [(round(float(rec_curve[i]), 4), round(float(prec_curve[i]), 4)) for i in pick]
    return PR(p, r, 2 * p * r / max(p + r, 1e-9), ap, len(at), curve)


THRESHOLDS = (0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5, 0.6, 0.7)


# Frames a fold's test block keeps out of its training on each side: LLVIP's annotated pairs are
# consecutive video frames, so a test frame's neighbours are near copies of it (SOURCE.md).
CV_GAP = 2


@dataclass
class CrossValidated:
    f1: float  # F1 of every held-out fold's detections under the choice made without it
    picks: list[tuple[str, float]]  # the (input form, threshold) each fold chose
    in_sample: tuple[str, float, float]  # the best (form, threshold) on all images, and its F1
    folds: int
    blocks: bool  # each fold a run of consecutive images (else interleaved)
    gap: int  # images left out of training on each side of a test block


def fold_split(n: int, folds: int, k: int, blocks: bool = True, gap: int = CV_GAP) -> tuple[np.ndarray, np.ndarray]:
    """(train, test) indices of fold ``k`` of ``folds`` over ``n`` images in their order. By blocks,
    fold k is the k-th run of consecutive images and the ``gap`` images either side of it train
    nothing; interleaved, fold k is every image i with i % folds == k (which, on video frames,
    puts a test frame's neighbours in training)."""
    idx = np.arange(n)
    if not blocks:
        return idx[idx % folds != k], idx[idx % folds == k]
    lo, hi = k * n // folds, (k + 1) * n // folds
    return idx[(idx < lo - gap) | (idx >= hi + gap)], idx[lo:hi]


def cross_validate(dets: dict[str, list[Detections]], truths: list[np.ndarray], folds: int,
                   thresholds: tuple[float, ...] = THRESHOLDS, blocks: bool = True,
                   gap: int = CV_GAP) -> CrossValidated:
    """Choose the input form and operating threshold on k-1 folds, score the fold left out; the F1
    of all held-out detections together is what the choice is worth on images it never saw.
    ``dets`` holds each form's detections of the same images (scored at any threshold), the
    images in their recorded order: by ``blocks`` a fold is a run of consecutive ones."""
    n = len(truths)
    folds = max(2, min(folds, n))

    def f1(form: str, th: float, idx: np.ndarray) -> float:
        return score([dets[form][i] for i in idx], [truths[i] for i in idx], threshold=th).f1

    choices = [(form, th) for form in dets for th in thresholds]
    kept: list[Detections] = []
    kept_truths: list[np.ndarray] = []
    picks = []
    for k in range(folds):
        train, test = fold_split(n, folds, k, blocks, gap)
        form, th = max(choices, key=lambda c: f1(c[0], c[1], train))
        picks.append((form, th))
        for i in test:  # the held-out detections, cut at the chosen threshold
            d = dets[form][i]
            keep = d.scores >= th
            kept.append(Detections(d.boxes[keep], d.scores[keep]))
            kept_truths.append(truths[i])
    everything = np.arange(n)
    best = max(choices, key=lambda c: f1(c[0], c[1], everything))
    return CrossValidated(score(kept, kept_truths, threshold=0.0).f1, picks,
                          (best[0], best[1], f1(best[0], best[1], everything)), folds, blocks, gap)
