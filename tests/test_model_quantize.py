"""`fusewatch model quantize`: an INT8 model that loads, detects and keeps the FP32 model's F1 within
0.02 on LLVIP and COCO (images the calibration did not see), and an FP16 one; each scored beside the
FP32 model with a verdict that follows from the figures it prints."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.conftest import MODEL, ROOT, requires_model


@requires_model()
def test_quantize_writes_an_int8_model_and_scores_it_beside_fp32(tmp_path: Path) -> None:
    from service.detect.detectors.onnx import OnnxDetector
    from service.tools.model import LOSS_LIMIT_F1

    out = tmp_path / "int8.onnx"
    r = subprocess.run([sys.executable, "-m", "service.cli", "model", "quantize", str(MODEL), str(out), "--frames", "16",
                        "--json"], cwd=ROOT, capture_output=True, text=True, timeout=170)
    assert r.returncode == 0, r.stderr[-2000:]
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert result["calibration_frames"] == 16
    det = OnnxDetector(str(out))  # an ONNX model onnxruntime runs, in the layout the detector reads
    assert det.layout == "yolox"
    for name in ("fp32", "int8"):
        assert result[name]["llvip_images"] == 33 and result[name]["coco_images"] == 20
    assert result["fp32"]["coco_f1"] > 0.7  # the FP32 model is scored as `fusewatch eval` scores it
    for k in ("llvip_f1", "coco_f1"):  # quantised whole, LLVIP's night frames lost every person (F1 0.014)
        assert result["fp32"][k] - result["int8"][k] <= LOSS_LIMIT_F1, (k, result)
    assert result["verdict"].startswith("within")
    bad = subprocess.run([sys.executable, "-m", "service.cli", "model", "quantize", str(tmp_path / "none.onnx"), str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "none.onnx: no such model" in bad.stderr


@requires_model()
def test_fp16_keeps_the_accuracy_and_a_fully_quantised_stem_is_said_to_lose_it(tmp_path: Path) -> None:
    fp16 = subprocess.run([sys.executable, "-m", "service.cli", "model", "quantize", str(MODEL), str(tmp_path / "fp16.onnx"),
                           "--format", "fp16", "--json"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert fp16.returncode == 0, fp16.stderr[-2000:]
    result = json.loads(fp16.stdout.strip().splitlines()[-1])
    assert result["calibration_frames"] == 0 and abs(result["fp32"]["coco_f1"] - result["fp16"]["coco_f1"]) < 0.005
    whole = subprocess.run([sys.executable, "-m", "service.cli", "model", "quantize", str(MODEL), str(tmp_path / "all.onnx"),
                            "--frames", "16", "--float-stem", "0"], cwd=ROOT, capture_output=True, text=True, timeout=170)
    assert whole.returncode == 0, whole.stderr[-2000:]
    assert "INT8 LOSES MORE THAN 0.02 F1 against FP32: keep the FP32 model" in whole.stdout
