"""``fusewatch export``: a labelled data set of unified images whose boxes are the truth, in the VOC
layout ``fusewatch eval`` reads and in COCO JSON."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from service.evaluate.dataset import samples
from service.tools.export import labels, sim_frames
from tests.conftest import ROOT


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "service.cli", "export", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def test_voc_export_reads_back_with_the_truths_boxes(tmp_path: Path) -> None:
    r = run("--sim", "--seconds", "3", "--every", "3", "--format", "voc", "--out", str(tmp_path), "--seed", "3")
    assert r.returncode == 0, r.stderr
    assert "wrote 30 images (train 24, val 3, test 3)" in r.stderr
    read = {s.name: s for split in ("train", "val", "test") for s in samples(tmp_path / split)}
    truth = {name: labels(t) for name, _, t in sim_frames(3, "default", 3, 3, "gray:0.3")}
    assert set(read) == set(truth)
    for name, s in read.items():
        want = np.array([b for b, _ in truth[name]], float).reshape(-1, 4)
        assert np.allclose(s.boxes, want, atol=0.06)  # one decimal in the XML
        assert s.visible is not None and cv2.imread(str(s.visible)).shape == (480, 640, 3)
    assert sum(len(s.boxes) for s in read.values()) > 30


def test_coco_export_is_a_coco_data_set(tmp_path: Path) -> None:
    r = run("--sim", "--seconds", "2", "--every", "6", "--format", "coco", "--form", "rgbdt", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    total = 0
    for split in ("train", "val", "test"):
        doc = json.loads((tmp_path / "annotations" / f"instances_{split}.json").read_text())
        assert doc["categories"] == [{"id": 1, "name": "person"}]
        ids = {im["id"] for im in doc["images"]}
        assert all(a["image_id"] in ids and a["category_id"] == 1 and len(a["bbox"]) == 4 for a in doc["annotations"])
        for im in doc["images"]:
            img = cv2.imread(str(tmp_path / im["file_name"]))
            assert img is not None and img.shape[:2] == (im["height"], im["width"])
        total += len(doc["images"])
    assert total == 10
    bad = run("--sim", "--split", "0.5,0.5", "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and "three fractions" in bad.stderr
