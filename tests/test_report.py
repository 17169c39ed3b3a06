"""docs/REPORT.md is written from the JSON lines the benchmarks and evaluations printed: the
figures in it are those, a run that was skipped says why, and the machine and revision are named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.report import write_report


def test_the_report_carries_the_json_it_was_given(tmp_path: Path) -> None:
    out = tmp_path / "report"
    out.mkdir()
    bench = [
        {"run": "stages", "stage": "fusion", "p50_ms": 0.4711, "p99_ms": 0.9, "mean_ms": 0.5, "per_s": 2000, "iterations": 9},
        {"run": "stages", "stage": "radar", "p50_ms": 0.336, "p99_ms": 0.38, "mean_ms": 0.34, "per_s": 2900, "iterations": 9,
         "openradar_p50_ms": 1.611},
        {"run": "pipeline_model", "p50_ms": 66.1, "p99_ms": 100.46, "per_s": 28.5, "gap_p50_ms": {"fusion->detect": 46.41},
         "fused_frames_skipped_by_detect": 16, "fused_frames_received_by_detect": 301, "pss_total_mb": 488.6,
         "pss_by_process_mb": {"detect": 106.6, "fusion": 84.1}, "processes": 9},
        {"run": "onnx_options", "skipped": "not there: /x/yolox_nano.onnx"},
    ]
    evals = [
        {"run": "tracking", "trackers": {"fusewatch": {"mota": 0.798, "idf1": 0.882, "num_switches": 24.0, "precision": 0.949,
                                                       "recall": 0.844, "hota": 0.701, "deta": 0.8, "assa": 0.62},
                                         "motpy": {"mota": 0.622, "idf1": 0.396, "num_switches": 249.0, "precision": 0.813,
                                                   "recall": 0.818}}},
        {"run": "terrain_omni", "summary": {"MNDVI": {"tpr": 0.9, "fpr": 0.085, "fp_per_tp": 0.25, "peak_fp_per_tp": 0.32},
                                            "TRF": {"tpr": 0.873, "fpr": 0.0085, "fp_per_tp": 0.026, "peak_fp_per_tp": 0.037}}},
        {"run": "llvip", "failed": ["boom"]},
        {"run": "llvip", "input": "late", "images": 33, "precision": 0.853, "recall": 0.78, "f1": 0.815, "ap50": 0.798},
        {"run": "llvip", "cross_validated_f1": 0.815, "folds": 5, "in_sample_best": "late", "in_sample_threshold": 0.3,
         "in_sample_f1": 0.815, "picks": ["late@0.3"] * 5},
        {"run": "llvip_flip", "cross_validated_f1": 0.782, "folds": 5, "in_sample_best": "late", "in_sample_threshold": 0.3,
         "in_sample_f1": 0.787, "picks": ["late@0.3"] * 5},
        {"run": "radar", "recording": "openradar_simple_frame_1", "targets": 4, "range_doppler_db": [[0.0, 3.0], [1.0, 20.0]],
         "range_max_m": 6.2, "velocity_max_mps": 10.3},
        {"run": "rig_radar-only", "rig": "radar-only", "seed": 60, "precision": 0.95, "recall": 0.7512,
         "speed_rms_err_mps": 0.2401},
        {"run": "rig_radar-only", "rig": "radar-only", "seed": 61, "precision": 0.9001, "recall": 0.8349,
         "speed_rms_err_mps": 0.1903},
        {"run": "rig_radar-only", "rig": "radar-only", "seed": "all", "precision": 0.9224, "recall": 0.7926,
         "distance_median_err_m": 0.0254, "speed_rms_err_mps": 0.2162, "with_speed": 0.9912, "heading_mean_err_rad": 0.3005,
         "recall_less_than_half_visible": float("nan")},
        {"run": "rig_live_radar-only", "rig": "radar-only", "live": True, "seed": 60, "precision": 0.97, "recall": 0.95,
         "speed_rms_err_mps": 0.2},
        {"run": "rig_live_radar-only", "rig": "radar-only", "live": True, "seed": "all", "precision": 0.9452,
         "recall": 0.9438, "distance_median_err_m": 0.0249, "speed_rms_err_mps": 0.177, "with_speed": 0.99,
         "heading_mean_err_rad": 0.16, "recall_less_than_half_visible": float("nan"), "truth_frames": 1000,
         "people_frames": 990},
        {"run": "gtrack", "live": True, "frames": 400, "of": 400, "count_agreement": 0.9525, "position_median_diff_m": 0.0647,
         "matched": 1212},
    ]
    (out / "bench.jsonl").write_text("".join(json.dumps(r) + "\n" for r in bench))
    (out / "eval.jsonl").write_text("".join(json.dumps(r) + "\n" for r in evals))
    report, readme = tmp_path / "REPORT.md", tmp_path / "README.md"
    readme.write_text("# x\n<!-- figures: written by make bench / make eval from docs/report/*.jsonl -->\nOLD TABLE\n"
                      "<!-- figures end -->\ntail\n")
    write_report(out, report, readme)
    text = report.read_text()
    assert "| fusion | 0.471 | 0.900 | paper 20 ms a frame |" in text
    assert "p50 66.10 ms, p99 100.46 ms, 28.5 people messages/s" in text and "fusion->detect 46.41" in text
    assert "488.6 MB" in text and "detect 106.6" in text
    assert "| fusewatch | 0.798 | 0.882 | 0.701 | 0.800 | 0.620 | 24 | 0.949 | 0.844 |" in text
    assert "| motpy | 0.622 | 0.396 | – |" in text
    assert "| TRF | 0.873 | 0.009 | 0.026 | 0.037 |" in text
    assert "onnx_options: skipped, not there: /x/yolox_nano.onnx" in text and "llvip: failed: ['boom']" in text
    # pooled over the scenes, with the worst scene beside it
    assert ("| radar-only | 0.922 | 0.793 | 0.900 / 0.751 | 2.5 cm | 0.216 m/s (99.1 %) | 0.240 | 0.300 rad | – "
            "| P, R ≥ 0.9; –; 0.2 m/s |") in text
    assert "| mirror image | 0.782 | late at 0.3, 0.787 | no |" in text  # a variant tried, beside what runs
    assert "recording openradar_simple_frame_1, targets 4, range_max_m 6.2" in text and "[[0.0" not in text
    assert "![range-Doppler map](report/rd_openradar_simple_frame_1.png)" in text
    assert (out / "rd_openradar_simple_frame_1.png").is_file()
    assert "![tracking metrics](report/tracking.png)" in text
    assert "git revision:" in text and "cores" in text
    table = readme.read_text()  # the README's figures, from the same JSON
    assert "| `bench radar` p50 | 0.336 ms | paper 4 ms; OpenRadar's DSP functions on the same cube 1.611 ms (4.8x) |" in table
    assert "OLD TABLE" not in table and table.endswith("<!-- figures end -->\ntail\n")
    assert "| whole service, YOLOX-Nano: capture → people p50 / p99, PSS | 66.10 / 100.46 ms, 488.6 MB | ≤ 30 / 60 ms" in table
    assert "| tracking MOTA / IDF1 / HOTA | 0.798 / 0.882 / 0.701 | on the same detections: motpy 0.622 / 0.396 / – |" in table
    assert ("| rig `radar-only` (simulated, seeds 60-69, one clock): P / R, distance, speed RMS | 0.922 / 0.793, 2.5 cm, "
            "0.216 m/s |") in table
    # the same rig through real processes, and on TI's recording through a replay
    assert ("| rig `radar-only` (simulated, seeds 60-69, real processes): P / R, distance, speed RMS | 0.945 / 0.944, "
            "2.5 cm, 0.177 m/s |") in table
    assert "| radar-only | 0.945 | 0.944 | 0.970 / 0.950 | 2.5 cm | 0.177 m/s (99.0 %) | 0.200 |" in text
    assert "Captures a people message came for: radar-only 99.0 %." in text
    assert "| radar-only on TI's recording through a replay (`eval-gtrack`): count agreement with gtrack, position " \
           "difference | 95.2 % of 400 frames, 6.5 cm | ≥ 90 %, ≤ 30 cm |" in table
    assert "400 of 400 frames, the person count agrees in 95.2 %, matched positions 6.5 cm apart" in text


def test_a_long_evaluation_shows_progress_on_a_terminal_and_keeps_stdout_for_its_results() -> None:
    import fcntl
    import os
    import struct
    import subprocess
    import sys
    import termios

    from tests.conftest import ROOT

    cmd = [sys.executable, "-m", "service.cli", "eval", "--sim", "--seeds", "1", "2", "--seconds", "1", "--json"]
    master, slave = os.openpty()  # stderr on a terminal of 80x24, as a user at a shell has it
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    r = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=slave, timeout=300)
    os.close(slave)
    shown = b""
    try:
        while chunk := os.read(master, 65536):
            shown += chunk
    except OSError:  # the terminal's other end is closed: all read
        pass
    os.close(master)
    assert r.returncode == 0
    assert b"scenes" in shown and b"2/2" in shown  # the bar, to its end
    rows = [json.loads(line) for line in r.stdout.decode().splitlines()]
    assert rows and all("precision" in row for row in rows)
    piped = subprocess.run(cmd, cwd=ROOT, capture_output=True, timeout=300)  # a log or CI: no bar
    assert piped.returncode == 0 and b"scenes" not in piped.stderr


def test_named_runs_run_again_and_the_others_rows_and_times_are_kept(tmp_path: Path) -> None:
    """`python -m bench.report eval llvip`: only the runs named run again; what the others
    measured stays, and each run's time is kept for the report's time of `make eval`."""
    from bench.report import run_all, took

    out = tmp_path / "report"
    fusion = ["bench", "fusion", "--json", "--iterations", "3"]
    runs = [("a", fusion, [tmp_path / "absent"]), ("b", fusion, [])]
    run_all("eval", runs, out=out)
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert rows[0] == {"run": "a", "skipped": f"not there: {tmp_path / 'absent'}"}
    assert rows[1]["run"] == "b" and rows[1]["stage"] == "fusion"
    (tmp_path / "absent").write_text("here now")
    run_all("eval", runs, only=["a"], out=out)
    again = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert again[0] == rows[1]  # b's row as it was
    assert again[1]["run"] == "a" and again[1]["stage"] == "fusion"
    times = json.loads((out / "eval_times.json").read_text())
    assert list(times) == ["a", "b"] and all(t > 0 for t in times.values())
    assert took(out)[0].startswith("Time on this machine: `make eval` ") and "(2 runs, " in took(out)[0]
    with pytest.raises(SystemExit, match="no run named c"):
        run_all("eval", runs, only=["c"], out=out)
