"""``fusewatch export``: a labelled data set of unified images whose boxes are the truth, in the VOC
layout ``fusewatch eval`` reads and in COCO JSON."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from service.evaluate.dataset import samples
from service.tools.export import TOF_RIG, labels, rig_frames, sim_frames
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


def coco_boxes(root: Path) -> dict[str, np.ndarray]:
    """Each image's person boxes (xywh) as pycocotools reads the export, every split; the images
    checked to be there at the size the annotations give."""
    from pycocotools.coco import COCO

    out = {}
    for split in ("train", "val", "test"):
        coco = COCO(str(root / "annotations" / f"instances_{split}.json"))
        assert coco.loadCats(coco.getCatIds()) == [{"id": 1, "name": "person"}]
        for im in coco.loadImgs(coco.getImgIds()):
            img = cv2.imread(str(root / im["file_name"]))
            assert img is not None and img.shape[:2] == (im["height"], im["width"])
            anns = coco.loadAnns(coco.getAnnIds(imgIds=[im["id"]]))
            out[Path(im["file_name"]).stem] = np.array([a["bbox"] for a in anns], float).reshape(-1, 4)
    return out


def test_coco_export_is_a_coco_data_set(tmp_path: Path) -> None:
    r = run("--sim", "--seconds", "2", "--every", "6", "--format", "coco", "--form", "rgbdt", "--out", str(tmp_path),
            "--seed", "3")
    assert r.returncode == 0, r.stderr
    read = coco_boxes(tmp_path)
    truth = {name: labels(t) for name, _, t in sim_frames(3, "default", 2, 6, "rgbdt")}
    assert set(read) == set(truth) and len(read) == 10
    for name, boxes in read.items():
        assert np.allclose(boxes, np.array([b for b, _ in truth[name]], float).reshape(-1, 4), atol=0.006)  # 2 decimals
    assert sum(len(b) for b in read.values()) > 10
    bad = run("--sim", "--split", "0.5,0.5", "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and "three fractions" in bad.stderr


def test_the_tof_papers_three_channel_image_exports_with_the_tof_images_boxes(tmp_path: Path) -> None:
    """`--form tof-radar`: the tof-radar rig's early fusion (depth, amplitude, radar image), its
    boxes those of the ToF image (352x287), not the RGB-D camera's."""
    r = run("--sim", "--form", "tof-radar", "--seconds", "2", "--every", "7", "--seed", "3", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    read = coco_boxes(tmp_path)
    frames = list(rig_frames(TOF_RIG, 3, 2, 7))
    assert set(read) == {name for name, _, _ in frames} and len(read) >= 8
    for name, frame, truth in frames:
        want = np.array([g.boxes["tof"] for g in truth.people if g.visible and "tof" in g.boxes
                         and g.visible_fraction >= 0.3], float).reshape(-1, 4)
        assert np.allclose(read[name], want, atol=0.006)
        img = cv2.imread(str(tmp_path / "train" / "images" / f"{name}.png")) if (tmp_path / "train" / "images" /
                                                                                 f"{name}.png").exists() else None
        if img is not None:
            assert img.shape == (287, 352, 3)
            assert np.array_equal(img, frame.unified)  # PNG: the network's input as the worker made it
    assert sum(len(b) for b in read.values()) >= 8


def test_a_recording_with_truth_exports_as_voc_that_eval_reads(tmp_path: Path) -> None:
    """A recording of the tof-radar rig's fused frames and the truth (as `fusewatch record` writes
    them) exported in the VOC layout `fusewatch eval` reads: the boxes are the truth's."""
    from schemas import Header, encode
    from service.recording import Recorder

    frames = list(rig_frames(TOF_RIG, 4, 1.5, 1))
    rec = Recorder(tmp_path / "tof.mcap", compress=True)
    for i, (_, frame, truth) in enumerate(frames):
        stamp = 1_800_000_000_000_000_000 + i * 28_571_428  # 35 fps
        rec.add("fusewatch/robot1/fused/tof0", "FusedFrame/1", encode(frame, Header(stamp_ns=stamp)), stamp, stamp)
        rec.add("fusewatch/robot1/sim/truth", "SimTruth/1", encode(truth, Header(stamp_ns=stamp)), stamp, stamp)
    rec.close()
    out = tmp_path / "voc"
    r = run("--recording", str(tmp_path / "tof.mcap"), "--form", "tof-radar", "--format", "voc", "--every", "4",
            "--out", str(out))
    assert r.returncode == 0, r.stderr
    read = {s.name: s for split in ("train", "val", "test") for s in samples(out / split)}
    assert len(read) == len(frames[::4])
    for i, (_, _, truth) in enumerate(frames[::4]):
        s = read[f"tof_{i:06d}"]
        want = np.array([b for b, _ in labels(truth, "tof")], float).reshape(-1, 4)
        assert np.allclose(s.boxes, want, atol=0.06)  # one decimal in the XML
        assert s.visible is not None and cv2.imread(str(s.visible)).shape == (287, 352, 3)
    bad = run("--recording", str(tmp_path / "tof.mcap"), "--form", "gray:0.3", "--out", str(tmp_path / "x"))
    assert bad.returncode != 0 and "no thermal" in bad.stderr  # a ToF frame has no thermal image to blend
