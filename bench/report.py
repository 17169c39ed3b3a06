"""``make bench`` / ``make eval``: run every benchmark or every evaluation as the commands a user
would run (`fusewatch bench ... --json`, `fusewatch eval... --json`), keep their JSON lines in
docs/report/, and write docs/REPORT.md from them: each figure beside its reference (the paper's,
or a peer measured in the same run), the machine, the package versions and the git revision;
and the README's table of the latest run (between its `figures` markers) from the same JSON.

    python -m bench.report bench      # docs/report/bench.jsonl, then REPORT.md
    python -m bench.report eval       # docs/report/eval.jsonl, then REPORT.md
    python -m bench.report eval-live  # the rigs through real processes: docs/report/eval_live.jsonl
    python -m bench.report eval llvip rig_tof-radar   # only these runs again, the rest kept
    python -m bench.report write      # REPORT.md from the JSON already there

Each kind's runs and how long each took go in docs/report/<kind>_times.json, so the report says
how long `make eval` took and which figures came from which target.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

from service.shared_files import DATA, REFERENCE_MODEL

ROOT = Path(__file__).resolve().parents[1]
MODEL = REFERENCE_MODEL
OUT = ROOT / "docs" / "report"
REPORT = ROOT / "docs" / "REPORT.md"
README = ROOT / "README.md"
BEGIN, END = "<!-- figures: written by make bench / make eval from docs/report/*.jsonl -->", "<!-- figures end -->"

# (name, fusewatch arguments, what it needs to exist)
BENCH_RUNS: list[tuple[str, list[str], list[Path]]] = [
    ("stages", ["bench", "--json"], []),
    ("sim", ["bench", "sim", "--json"], []),
    ("onnx_options", ["bench", "onnx_options", "--json"], [MODEL]),
    ("transport", ["bench", "transport", "--json"], []),
    ("ros2", ["bench", "ros2", "--json"], []),
    ("fleet", ["bench", "fleet", "--json"], []),
    ("pipeline", ["bench", "pipeline", "--json"], []),
    ("pipeline_model", ["bench", "pipeline", "--model", str(MODEL), "--json"], [MODEL]),
]
LLVIP = DATA / "llvip_visible_thermal" / "annotated_pairs"
LLVIP_TRIED_FORMS = ("rgb", "fused:gray:0.3", "late", "late:wbf")
# name: (input forms, more arguments); each scored by the cross-validated F1 beside what runs
LLVIP_TRIED: dict[str, tuple[tuple[str, ...], list[str]]] = {
    "flip": (LLVIP_TRIED_FORMS, ["--tta", "flip"]), "tiles": (LLVIP_TRIED_FORMS, ["--tiles", "2"]),
    "flip_tiles": (LLVIP_TRIED_FORMS, ["--tta", "flip", "--tiles", "2"]),
    "box_matching": (("late", "late:iou=0.45", "late:iou=0.6"), []),
}
LLVIP_TRIED_LABELS = {"flip": "mirror image", "tiles": "tiles", "flip_tiles": "mirror image + tiles",
                      "box_matching": "box matching IoU, by the folds"}
RIGS = ROOT / "deploy" / "rigs"
GTRACK = DATA / "radar_ti_gtrack_people_counting"
RIG_NAMES = ("thermal-rgbd", "tof-radar", "camera-laser", "radar-only")
# Ten scenes: the figures of two (60, 61) moved by up to 0.02 from one pair of seeds to the next
# (camera-laser recall 0.933 on 60, 61, 0.983 on 62 alone), more than most targets' margins.
RIG_SEEDS = tuple(str(s) for s in range(60, 70))
# the targets per rig: P and R, distance median, speed RMS
RIG_TARGETS = {"thermal-rgbd": "P, R ≥ 0.95; 5 cm; 0.15 m/s", "tof-radar": "P, R ≥ 0.95; 5 cm; 0.2 m/s",
               "camera-laser": "P, R ≥ 0.95; 10 cm; 0.2 m/s", "radar-only": "P, R ≥ 0.9; –; 0.2 m/s"}
EVAL_RUNS: list[tuple[str, list[str], list[Path]]] = [
    ("llvip", ["eval", str(LLVIP), "--model", str(MODEL), "--cv", "5", "--json"], [LLVIP, MODEL]),
    # what the field does for small, dark people, each kept only if it raises the cross-validated F1
    *[(f"llvip_{name}", ["eval", str(LLVIP), "--model", str(MODEL), "--inputs", *forms, *extra, "--cv", "5", "--json"],
       [LLVIP, MODEL]) for name, (forms, extra) in LLVIP_TRIED.items()],
    ("people_sim", ["eval", "--sim", "--seeds", "1", "2", "3", "4", "--seconds", "20", "--json"], []),
    ("people_sim_held_out", ["eval", "--sim", "--seeds", "9", "10", "--seconds", "20", "--json"], []),
    ("tracking", ["eval-tracking", "--seeds", "1", "2", "3", "4", "--seconds", "20", "--json"], []),
    ("terrain_omni", ["eval-terrain", "--sim", "--seeds", *map(str, range(100, 110)), "--roc", "--json"], []),
    ("terrain_camera", ["eval-terrain", "--sim", "--view", "camera", "--seeds", *map(str, range(100, 110)), "--json"], []),
    ("laser", ["eval-laser", "--json"], [DATA / "laser_leg_tracker" / "training_scans_res0.33"]),
    # each rig on scenes no choice was made on (60 and 61 were scored after each change; 62-69 were
    # first run when the ten replaced those two)
    *[(f"rig_{name}", ["eval", "--sim", "--rig", str(RIGS / f"{name}.toml"), "--model", str(MODEL), "--seeds", *RIG_SEEDS,
                       "--seconds", "15", "--speed-from-age", "0", "--json"], [MODEL] if name == "camera-laser" else [])
      for name in RIG_NAMES],
    ("gtrack_in_process", ["eval-gtrack", "--in-process", "--json"], [GTRACK]),
    ("radar", ["eval-radar", "--json"], [DATA]),
]
# `make eval-live`: the same scenes through real processes (`fusewatch run`), scored as a subscriber
# of `people` receives them; apart from `make eval` since each runs on the wall clock (15 s a seed,
# ten seeds, four rigs: 12 minutes by themselves)
EVAL_LIVE_RUNS: list[tuple[str, list[str], list[Path]]] = [
    *[(f"rig_live_{name}", ["eval", "--sim", "--rig", str(RIGS / f"{name}.toml"), "--live", "--model", str(MODEL),
                            "--seeds", *RIG_SEEDS, "--seconds", "15", "--speed-from-age", "0", "--json"],
       [MODEL] if name == "camera-laser" else []) for name in RIG_NAMES],
    ("gtrack", ["eval-gtrack", "--json"], [GTRACK]),
]


# `make eval`'s runs are on one simulated clock each, so two at a time (one a core) measure the same
# as one at a time, in about half the time; benchmarks and the live rigs measure time, so run alone
PARALLEL = {"bench": 1, "eval": 2, "eval_live": 1}


def _one(i: int, n: int, name: str, args: list[str], needs: list[Path]) -> tuple[list[dict[str, Any]], float | None]:
    """One run's JSON lines (or why it was skipped or failed) and how long it took."""
    missing = [str(p) for p in needs if not p.exists()]
    print(f"[{i}/{n}] {name}: fusewatch {' '.join(args)}", file=sys.stderr, flush=True)
    if missing:
        print(f"    {name} skipped: {missing}", file=sys.stderr, flush=True)
        return [{"run": name, "skipped": f"not there: {', '.join(missing)}"}], None
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "service.cli", *args], cwd=ROOT, capture_output=True, text=True)
    took = round(time.monotonic() - t0, 1)
    if r.returncode != 0:
        print(f"    {name} failed in {took} s", file=sys.stderr, flush=True)
        return [{"run": name, "failed": (r.stderr or r.stdout).strip().splitlines()[-1:], "seconds": took}], took
    print(f"    {name}: {took} s", file=sys.stderr, flush=True)
    return [{"run": name, **json.loads(line)} for line in r.stdout.splitlines() if line.startswith("{")], took


def run_all(kind: str, runs: list[tuple[str, list[str], list[Path]]], only: list[str] | None = None,
            out: Path = OUT) -> None:
    """Run ``runs`` (or those named in ``only``, keeping the other runs' rows from before) and
    keep their JSON lines in docs/report/<kind>.jsonl, their times in <kind>_times.json (and the
    whole target's, ``wall``)."""
    from concurrent.futures import ThreadPoolExecutor

    out.mkdir(parents=True, exist_ok=True)
    unknown = sorted(set(only or []) - {name for name, _, _ in runs})
    if unknown:
        raise SystemExit(f"bench.report {kind}: no run named {', '.join(unknown)} (runs: "
                         f"{', '.join(name for name, _, _ in runs)})")
    chosen = [r for r in runs if only is None or r[0] in only]
    lines = [x for x in _load(out, kind) if only is not None and x.get("run") not in only]
    times_path = out / f"{kind}_times.json"
    times: dict[str, float] = json.loads(times_path.read_text()) if only is not None and times_path.exists() else {}
    t0 = time.monotonic()
    with ThreadPoolExecutor(PARALLEL.get(kind, 1)) as pool:
        results = list(pool.map(lambda item: _one(item[0], len(chosen), *item[1]), enumerate(chosen, 1)))
    for (name, _, _), (rows, took) in zip(chosen, results):
        lines += rows
        if took is not None:
            times[name] = took
    (out / f"{kind}.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    kept = {name: times[name] for name, _, _ in runs if name in times}
    if only is None:
        kept["wall"] = round(time.monotonic() - t0, 1)
    times_path.write_text(json.dumps(kept, indent=1) + "\n")


def machine() -> dict[str, Any]:
    cpu = ""
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                   if line.startswith("model name"))
    except (OSError, StopIteration):
        cpu = platform.processor()
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--", ".", ":!docs"], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip()  # the report's own files do not count
    versions = {}
    for pkg in ("numpy", "opencv-python-headless", "onnxruntime", "eclipse-zenoh", "scipy", "pydantic", "motmetrics",
                "motpy"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = "not installed"
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "system": platform.platform(),
            "git": rev + (" (with uncommitted changes)" if dirty else ""), "packages": versions}


def _load(out: Path, kind: str) -> list[dict[str, Any]]:
    path = out / f"{kind}.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def _f(v: Any, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and v != v):  # none, or NaN: nothing measured it
        return "–"
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def bench_section(rows: list[dict[str, Any]], plots: list[str]) -> list[str]:
    out = ["## Benchmarks (`make bench`)", ""]
    if "latency_cdf.png" in plots:
        out += ["![latency CDF](report/latency_cdf.png)", ""]
    stages = [r for r in rows if r.get("run") == "stages"]
    papers = {"fusion": "paper 20 ms a frame", "radar": "paper 4 ms", "omni_unwrap": "≤ 2 ms (issue)"}
    if stages:
        out += ["One core, one thread, the code the service runs.", "", "| stage | p50 ms | p99 ms | beside it |",
                "| --- | --- | --- | --- |"]
        for r in stages:
            extra = {k: v for k, v in r.items() if k not in ("run", "stage", "p50_ms", "p99_ms", "mean_ms", "per_s",
                                                              "iterations")}
            beside = "; ".join(x for x in [papers.get(r["stage"], ""), ", ".join(f"{k} {v}" for k, v in extra.items())]
                               if x)
            out.append(f"| {r['stage']} | {_f(r.get('p50_ms'), 3)} | {_f(r.get('p99_ms'), 3)} | {beside} |")
        out.append("")
    for name, title in (("pipeline", "thermal detector"), ("pipeline_model", "YOLOX-Nano")):
        p = next((r for r in rows if r.get("run") == name and "p50_ms" in r), None)
        skipped = next((r for r in rows if r.get("run") == name and ("skipped" in r or "failed" in r)), None)
        if p is None:
            if skipped:
                out += [f"Whole service, {title}: {skipped.get('skipped') or skipped.get('failed')}", ""]
            continue
        out += [f"### Whole service, {title} (`fusewatch bench pipeline`{' --model' if name == 'pipeline_model' else ''})",
                "", f"capture → `people` as a subscriber receives it: p50 {_f(p['p50_ms'])} ms, p99 {_f(p['p99_ms'])} ms, "
                f"{_f(p['per_s'], 1)} people messages/s (target p50 ≤ 30 / p99 ≤ 60 ms with the model, ≤ 20 / 40 without; "
                f"the paper's whole system: 3.5 frames/s); {p.get('fused_frames_skipped_by_detect')} fused frames skipped "
                f"by the detector of {p.get('fused_frames_received_by_detect')}. Where the time goes (p50 ms): "
                + ", ".join(f"{k} {v}" for k, v in (p.get("gap_p50_ms") or {}).items()) + ".", "",
                f"Memory, proportional set size of all {p.get('processes')} processes: {_f(p.get('pss_total_mb'), 1)} MB "
                "(target ≤ 400; ≤ 350 with YOLOX-Nano): "
                + ", ".join(f"{k} {v}" for k, v in (p.get("pss_by_process_mb") or {}).items()), "", *_cpu_lines(p)]
        if f"memory_{name}.png" in plots:
            out += [f"![memory per process](report/memory_{name}.png)", ""]
    for name in ("sim", "onnx_options", "transport", "ros2", "fleet"):
        r = next((r for r in rows if r.get("run") == name and "skipped" not in r and "failed" not in r), None)
        if r:
            out += [f"`bench {name}`: " + ", ".join(f"{k} {v}" for k, v in r.items() if k not in ("run", "stage")), ""]
    return out + not_run(rows)


def _cpu_lines(p: dict[str, Any]) -> list[str]:
    """Where the CPU goes: each process's share of one core, and each worker's stages."""
    if "core_percent_by_process" not in p:
        return []
    stages = "; ".join(f"{name} " + ", ".join(f"{k} {v}" for k, v in st.items())
                       for name, st in (p.get("stage_p50_ms") or {}).items())
    return [f"CPU, per cent of one core: {_f(p['core_percent_total'], 1)} in all, "
            f"{_f(p['core_percent_beyond_sim'], 1)} beyond the simulated sensors (target ≤ "
            f"{_f(p['core_percent_beyond_sim_target'], 0)} with the thermal detector): "
            + ", ".join(f"{k} {v}" for k, v in p["core_percent_by_process"].items())
            + f". Stages (p50 ms a frame): {stages}.", ""]


def not_run(rows: list[dict[str, Any]]) -> list[str]:
    """A run skipped (its data or model is not there) or failed, and why."""
    lines = [f"- {r['run']}: {'skipped, ' + r['skipped'] if 'skipped' in r else 'failed: ' + str(r['failed'])}"
             for r in rows if "skipped" in r or "failed" in r]
    return lines + [""] if lines else []


def _llvip_rows(rows: list[dict[str, Any]], plots: list[str]) -> list[str]:
    """Detection per input form on the LLVIP pairs, the cross-validation and the variants tried."""
    out: list[str] = []
    llvip = [r for r in rows if r.get("run") == "llvip" and "input" in r]
    if llvip:
        out += ["### Detection on the real LLVIP pairs (YOLOX-Nano, pretrained)", "",
                "| input | images | P | R | F1 | AP50 |", "| --- | --- | --- | --- | --- | --- |"]
        out += [f"| {r['input']} | {r['images']} | {r['precision']} | {r['recall']} | {r['f1']} | {r['ap50']} |" for r in llvip]
        out += ["", "The paper: pretrained 0.3-gray F1 0.7985, trained 0.94. These 33 pairs were looked at while "
                "building the detector (in-sample).", ""]
        if "pr_llvip.png" in plots:
            out += ["![precision-recall curves](report/pr_llvip.png)", ""]
        cv = next((r for r in rows if r.get("run") == "llvip" and "cross_validated_f1" in r), None)
        if cv:
            out += [f"Input form and operating threshold chosen by {cv['folds']}-fold cross-validation, each fold a "
                    f"block of consecutive frames ({cv.get('gap', 0)} frames either side of it not trained on), scored "
                    f"on the block left out: F1 {cv['cross_validated_f1']} (the figure to trust; with the folds "
                    f"interleaved, a test frame's neighbours in training: {cv.get('interleaved_f1', '–')}; "
                    f"in-sample best: {cv['in_sample_best']} at "
                    f"{cv['in_sample_threshold']}, F1 {cv['in_sample_f1']}; the folds chose {', '.join(cv['picks'])}).", ""]
        tried = [(name, r) for name in LLVIP_TRIED for r in rows if r.get("run") == f"llvip_{name}" and "cross_validated_f1" in r]
        if tried and cv:
            out += ["Tried for small and dark people (test-time mirror image, a 2x2 grid of tiles, weighted box fusion "
                    "`late:wbf` beside late fusion's probabilistic OR; thermal contrast is normalised per image (CLAHE) in "
                    f"every form), each over {', '.join(LLVIP_TRIED_FORMS)}; and late fusion's box matching (IoU 0.3, "
                    "0.45, 0.6) chosen by the folds. Each is kept only if the F1 cross-validated by blocks of "
                    "consecutive frames rises:", "",
                    "| variant | cross-validated F1 | in-sample best | better than none |", "| --- | --- | --- | --- |",
                    f"| none | {cv['cross_validated_f1']} | {cv['in_sample_best']} at {cv['in_sample_threshold']}, "
                    f"{cv['in_sample_f1']} | (what runs) |"]
            out += [f"| {LLVIP_TRIED_LABELS[name]} | {r['cross_validated_f1']} | {r['in_sample_best']} at "
                    f"{r['in_sample_threshold']}, {r['in_sample_f1']} | "
                    f"{'yes' if r['cross_validated_f1'] > cv['cross_validated_f1'] else 'no'} |" for name, r in tried]
            out.append("")
    return out


def _people_rows(rows: list[dict[str, Any]], plots: list[str]) -> list[str]:
    """The people record on the simulated scene, chosen-on and held-out seeds."""
    out: list[str] = []
    for name, title in (("people_sim", "seeds 1-4"), ("people_sim_held_out", "seeds 9-10, held out")):
        total = next((r for r in rows if r.get("run") == name and r.get("seed") == "all"), None)
        if total:
            out += [f"### The people record on the simulated scene ({title}, 20 s each)", "",
                    ", ".join(f"{k} {_f(v, 3) if isinstance(v, float) else v}" for k, v in total.items()
                              if k not in ("run", "seed")), "", "Reference: direction error 0.146 rad (the paper's).", ""]
    return out


def _radar_laser_rows(rows: list[dict[str, Any]], plots: list[str]) -> list[str]:
    """The radar chain and the leg finder on the real recordings."""
    out: list[str] = []
    radar = [r for r in rows if r.get("run") == "radar" and "recording" in r]
    if radar:
        out += ["### The radar chain on the real recordings (no positions in any: what each SOURCE.md says)", ""]
        out += ["- " + ", ".join(f"{k} {v}" for k, v in r.items() if k not in ("run", "range_doppler_db"))
                for r in radar]
        out += ["", "Reference: the paper's chain 4 ms a frame.", ""]
        out += [f"![range-Doppler map](report/rd_{r['recording']}.png)" for r in radar
                if f"rd_{r['recording']}.png" in plots]
        out.append("")
    laser = next((r for r in rows if r.get("run") == "laser" and "recall" in r), None)
    if laser:
        neg = laser.get("negative") or [{}]
        out += ["### Legs in the real leg_tracker laser scans (geometry alone)", "",
                f"{laser['annotated_legs']} annotated legs: recall {laser['recall']}, precision {laser['precision']} "
                "inside the box the annotations were made in; in the empty rooms "
                f"{_f(neg[0].get('false_legs_per_scan'))} false legs a scan (furniture legs): a baseline, not a person "
                "detector (leg_tracker itself trains a classifier).", ""]
    return out


def _rig_table(rows: list[dict[str, Any]], prefix: str) -> list[str]:
    """A row per rig of run PREFIX+name: P, R and speed over all the scenes together; beside them,
    the lowest P and R of one scene and the highest speed RMS."""
    out = ["| rig | P | R | lowest P / R of a scene | distance median | speed RMS (of people with a speed) "
           "| highest of a scene | heading | recall < half visible | target |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name in RIG_NAMES:
        r = find(rows, f"{prefix}{name}", "seed", "all")
        if r is None:
            continue
        scenes = [s for s in rows if s.get("run") == f"{prefix}{name}" and s.get("seed") != "all"]
        low_p, low_r = (_f(min((s[k] for s in scenes), default=None), 3) for k in ("precision", "recall"))
        high_v = _f(max((s["speed_rms_err_mps"] for s in scenes), default=None), 3)
        out.append(f"| {name} | {_f(r['precision'], 3)} | {_f(r['recall'], 3)} | {low_p} / {low_r} "
                   f"| {_f(100 * r['distance_median_err_m'], 1)} cm "
                   f"| {_f(r['speed_rms_err_mps'], 3)} m/s ({_f(100 * r['with_speed'] if 'with_speed' in r else None, 1)} %) "
                   f"| {high_v} | {_f(r['heading_mean_err_rad'], 3)} rad "
                   f"| {_f(r['recall_less_than_half_visible'], 3)} | {RIG_TARGETS[name]} |")
    return out


def _rig_rows(rows: list[dict[str, Any]], plots: list[str]) -> list[str]:
    """Every rig on the simulated scene, on one clock and through real processes; radar-only on
    TI's recording beside gtrack."""
    out: list[str] = []
    rigs = [(name, r) for name in RIG_NAMES for r in rows if r.get("run") == f"rig_{name}" and r.get("seed") == "all"]
    if rigs:
        out += [f"### Each rig on the simulated scene (`eval --sim --rig`, seeds {RIG_SEEDS[0]}-{RIG_SEEDS[-1]}, 15 s each)", "",
                "Every process's own step on one simulated clock; every person at least half visible within the rig's "
                "range (6 m with RGB-D, 4.5 m with ToF or radar alone), speed and heading from a track's first frame "
                "on (its first second included), the same scoring for every rig. P, R and speed over all the scenes "
                "together; beside them, the lowest P and R of one scene and the highest speed RMS.", "",
                *_rig_table(rows, "rig_")]
        if any(r.get("run", "").startswith("rig_live_") for r in rows):
            out += ["", "Through real processes (`make eval-live`; `eval --sim --rig --live`: `fusewatch run` on "
                    "the rig's simulated sensors, every process its own, on this machine's cores), the same seeds, "
                    "15 s each from the first people message, scored by the same scoring as a subscriber of "
                    "`people` receives them (frames the workers skipped are not scored: their people are the ones before):", "",
                    *_rig_table(rows, "rig_live_")]
            shares = []
            for name in RIG_NAMES:
                r = find(rows, f"rig_live_{name}", "seed", "all")
                if r and r.get("truth_frames"):
                    shares.append(f"{name} {_f(100 * r['people_frames'] / r['truth_frames'], 1)} %")
            if shares:
                out += ["", "Captures a people message came for: " + ", ".join(shares) + "."]
        out += ["", "Reference: heading error 0.146 rad (the ToF paper's).", ""]
        tof = next((r for name, r in rigs if name == "tof-radar" and "radial_velocity_err_close_mps" in r), None)
        if tof:
            out += [f"The ToF paper's known failure, measured: a person's radial velocity (from the radar target they are "
                    f"given) is off by {_f(tof['radial_velocity_err_alone_mps'], 3)} m/s (median) alone and by "
                    f"{_f(tof['radial_velocity_err_close_mps'], 3)} m/s with someone within 0.6 m; "
                    f"{_f(100 * tof['with_radial_velocity'], 0)} % of the people found have one.", ""]
    for run, how in (("gtrack", "its point clouds replayed as RadarPoints in place of the rig's radar, through real "
                                "processes, the people as a subscriber receives them (`make eval-live`)"),
                     ("gtrack_in_process", "the same steps fed frame by frame in one process")):
        g = find(rows, run, "count_agreement")
        if g:
            out.append(f"- radar-only on TI's people-counting recording beside gtrack's tracks (`eval-gtrack`), {how}: "
                       f"{g['frames']} of {g['of']} frames, the person count agrees in "
                       f"{_f(100 * g['count_agreement'], 1)} %, matched positions {_f(100 * g['position_median_diff_m'], 1)} "
                       f"cm apart (median); targets 90 %, 30 cm.")
    return out


def _tracking_rows(rows: list[dict[str, Any]], plots: list[str]) -> list[str]:
    """fusewatch's tracker and the peers on the same detections."""
    out: list[str] = []
    trk = next((r for r in rows if r.get("run") == "tracking" and "trackers" in r), None)
    if trk:
        out += ["### Tracking (py-motmetrics at IoU ≥ 0.5, TrackEval's HOTA; every person in view)", "",
                "| tracker | MOTA | IDF1 | HOTA | DetA | AssA | ID switches | precision | recall |",
                "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for name, m in trk["trackers"].items():
            out.append(f"| {name} | {m['mota']:.3f} | {m['idf1']:.3f} | {_f(m.get('hota'), 3)} | {_f(m.get('deta'), 3)} "
                       f"| {_f(m.get('assa'), 3)} | {int(m['num_switches'])} | {m['precision']:.3f} | {m['recall']:.3f} |")
        out += ["", "The peers (motpy, norfair) are fed the very detections fusewatch's tracker got."]
        if "tracking.png" in plots:
            out += ["", "![tracking metrics](report/tracking.png)"]
        out += [f"{module} was not installed, not scored: {how}." for module, how in trk.get("not_run", {}).items()]
        out.append("")
    return out


def _terrain_rows(rows: list[dict[str, Any]], plots: list[str]) -> list[str]:
    """Vegetation on the simulated terrain scene."""
    out: list[str] = []
    for name, title in (("terrain_omni", "mirror cameras"), ("terrain_camera", "ordinary cameras")):
        s = next((r for r in rows if r.get("run") == name and "summary" in r), None)
        if s:
            out += [f"### Vegetation, {title} (simulated terrain scene, seeds 100-109)", "",
                    "| method | TP rate | FP rate | FP/TP | peak FP/TP |", "| --- | --- | --- | --- | --- |"]
            for method, m in s["summary"].items():
                out.append(f"| {method} | {m['tpr']:.3f} | {m['fpr']:.3f} | {m['fp_per_tp']:.3f} | {m['peak_fp_per_tp']:.3f} |")
            out += ["| the paper, MNDVI → TRF (average) | 0.867 → 0.752 | 0.325 → 0.118 | 0.373 → 0.156 | 0.685 → 0.394 |", ""]
            if f"roc_{name}.png" in plots:
                out += [f"![ROC](report/roc_{name}.png)", ""]
    return out


def took(out: Path = OUT) -> list[str]:
    """How long `make eval` and `make eval-live` took: the sum of their runs' times."""
    said = []
    for kind, target in (("eval", "make eval"), ("eval_live", "make eval-live")):
        path = out / f"{kind}_times.json"
        if path.exists():
            times = json.loads(path.read_text())
            wall = times.pop("wall", None)
            said.append(f"`{target}` {wall / 60:.1f} min" if wall is not None else f"`{target}`")
            said[-1] += f" ({len(times)} runs, {sum(times.values()) / 60:.1f} min of runs)"
    return ["Time on this machine: " + "; ".join(said) + ".", ""] if said else []


def eval_section(rows: list[dict[str, Any]], plots: list[str]) -> list[str]:
    out = ["## Evaluations (`make eval`; the rigs through real processes: `make eval-live`)", "", *took()]
    for section in (_llvip_rows, _people_rows, _radar_laser_rows, _rig_rows, _tracking_rows, _terrain_rows):
        out += section(rows, plots)
    return out + not_run(rows)


def _plot_pipeline(plt: Any, save: Callable[[Any, str], None], bench: list[dict[str, Any]]) -> None:
    """Memory per process and the latency CDF of each whole-service run."""
    for r in bench:
        if r.get("run", "").startswith("pipeline") and r.get("pss_by_process_mb"):
            fig, ax = plt.subplots(figsize=(7, 3))
            items = sorted(r["pss_by_process_mb"].items(), key=lambda kv: -kv[1])
            ax.bar([k for k, _ in items], [v for _, v in items])
            ax.set_ylabel("PSS MB")
            ax.set_title(f"memory per process ({r['run']}): {r['pss_total_mb']} MB")
            ax.tick_params(axis="x", rotation=30)
            save(fig, f"memory_{r['run']}.png")
    cdfs = [r for r in bench if r.get("run", "").startswith("pipeline") and r.get("latency_cdf_ms")]
    if cdfs:
        fig, ax = plt.subplots(figsize=(5, 3))
        for r in cdfs:
            cdf = r["latency_cdf_ms"]  # evenly spaced percentiles, 0 to 100
            ax.plot(cdf, [i / (len(cdf) - 1) for i in range(len(cdf))], label=r["run"])
        ax.axvline(30, color="grey", linestyle=":", label="p50 target (model)")
        ax.set_xlabel("capture -> people as a subscriber gets it, ms")
        ax.set_ylabel("share of messages")
        ax.legend(fontsize=7)
        save(fig, "latency_cdf.png")


def _plot_detection_tracking(plt: Any, save: Callable[[Any, str], None], evals: list[dict[str, Any]]) -> None:
    """Precision-recall curves of the LLVIP inputs; the tracking metrics."""
    curves = [r for r in evals if r.get("run") == "llvip" and r.get("pr_curve")]
    if curves:
        fig, ax = plt.subplots(figsize=(4.5, 4))
        for r in curves:
            if r["input"] in ("rgb", "thermal", "late", "fused:gray:0.3", "fused:color:0.3"):
                ax.plot([p[0] for p in r["pr_curve"]], [p[1] for p in r["pr_curve"]], label=f"{r['input']} (AP {r['ap50']})")
        ax.set_xlabel("recall")
        ax.set_ylabel("precision")
        ax.set_title("LLVIP pairs, YOLOX-Nano")
        ax.legend(fontsize=7)
        save(fig, "pr_llvip.png")
    trk = next((r for r in evals if r.get("run") == "tracking" and "trackers" in r), None)
    if trk:
        fig, ax = plt.subplots(figsize=(5, 3))
        metrics = [m for m in ("mota", "idf1", "hota") if all(m in t for t in trk["trackers"].values())]
        for i, (name, t) in enumerate(trk["trackers"].items()):
            ax.bar([j + 0.25 * i for j in range(len(metrics))], [t[m] for m in metrics], width=0.25, label=name)
        ax.set_xticks([j + 0.25 for j in range(len(metrics))], [m.upper() for m in metrics])
        ax.set_ylim(0, 1)
        ax.set_title("tracking on the same detections (simulated scenes)", fontsize=9)
        ax.legend(fontsize=7)
        save(fig, "tracking.png")


def _plot_recordings(plt: Any, save: Callable[[Any, str], None], evals: list[dict[str, Any]]) -> None:
    """A range-Doppler map per radar recording; the vegetation ROC."""
    for r in evals:
        if r.get("run") == "radar" and r.get("range_doppler_db"):
            fig, ax = plt.subplots(figsize=(5, 3))
            v, rmax = r["velocity_max_mps"], r["range_max_m"]
            im = ax.imshow(r["range_doppler_db"], aspect="auto", origin="lower", extent=(0, rmax, -v, v), cmap="viridis")
            fig.colorbar(im, ax=ax, label="dB over the median cell")
            ax.set_xlabel("range, m")
            ax.set_ylabel("radial velocity, m/s")
            ax.set_title(f"range-Doppler, {r['recording']} (middle frame)", fontsize=9)
            save(fig, f"rd_{r['recording']}.png")
        if "roc" in r:
            fig, ax = plt.subplots(figsize=(4, 4))
            for method in ("mndvi", "trf"):
                pts = sorted(p[method] for p in r["roc"])
                ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=method.upper())
            ax.set_xlabel("false-positive rate")
            ax.set_ylabel("true-positive rate")
            ax.set_title(f"vegetation ROC ({r['run']})")
            ax.legend()
            save(fig, f"roc_{r['run']}.png")


def make_plots(out: Path, bench: list[dict[str, Any]], evals: list[dict[str, Any]]) -> list[str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    made: list[str] = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        made.append(name)

    _plot_pipeline(plt, save, bench)
    _plot_detection_tracking(plt, save, evals)
    _plot_recordings(plt, save, evals)
    return made


def headline(bench: list[dict[str, Any]], evals: list[dict[str, Any]]) -> list[str]:
    """The README's table of the latest run: a row per figure a user checks first, from the JSON."""
    rows = _bench_headline(bench) + _eval_headline(evals)
    if not rows:
        return []
    return ["| figure (latest `make bench` / `make eval`) | measured | reference |", "| --- | --- | --- |", *rows]


def find(kind: list[dict[str, Any]], run: str, key: str, value: Any = None) -> dict[str, Any] | None:
    """The first row of a run that has the key (with that value, if given)."""
    return next((r for r in kind if r.get("run") == run and key in r and (value is None or r.get(key) == value)), None)


def _bench_headline(bench: list[dict[str, Any]]) -> list[str]:
    rows = []
    for run, title, target in (("pipeline", "thermal detector", "20 / 40"), ("pipeline_model", "YOLOX-Nano", "30 / 60")):
        p = find(bench, run, "p50_ms")
        if p:
            rows.append(f"| whole service, {title}: capture → people p50 / p99, PSS | {_f(p['p50_ms'])} / "
                        f"{_f(p['p99_ms'])} ms, {_f(p.get('pss_total_mb'), 1)} MB | ≤ {target} ms, ≤ 400 MB |")
    for stage, ref in (("fusion", "paper 20 ms"), ("radar", "paper 4 ms"), ("omni_unwrap", "≤ 2 ms")):
        s = find(bench, "stages", "stage", stage)
        if s:
            peer = s.get("openradar_p50_ms")
            if isinstance(peer, float):  # a number when OpenRadar ran beside it, else why not
                ref += f"; OpenRadar's DSP functions on the same cube {peer:.3f} ms ({peer / s['p50_ms']:.1f}x)"
            rows.append(f"| `bench {stage}` p50 | {_f(s['p50_ms'], 3)} ms | {ref} |")
    return rows


def _detection_rows(evals: list[dict[str, Any]]) -> list[str]:
    """LLVIP's late fusion and each rig on the simulated scene (one clock and real processes)."""
    rows = []
    late = find(evals, "llvip", "input", "late")
    cv = find(evals, "llvip", "cross_validated_f1")
    if late:
        rows.append(f"| LLVIP late fusion F1 (in-sample / 5-fold CV) | {late['f1']} / "
                    f"{cv['cross_validated_f1'] if cv else '–'} | paper pretrained 0.7985 |")
    for name in RIG_NAMES:
        for run, how in ((f"rig_{name}", "one clock"), (f"rig_live_{name}", "real processes")):
            r = find(evals, run, "seed", "all")
            if r:
                rows.append(f"| rig `{name}` (simulated, seeds {RIG_SEEDS[0]}-{RIG_SEEDS[-1]}, {how}): P / R, distance, "
                            f"speed RMS | {_f(r['precision'], 3)} / {_f(r['recall'], 3)}, "
                            f"{_f(100 * r['distance_median_err_m'], 1)} cm, {_f(r['speed_rms_err_mps'], 3)} m/s "
                            f"| {RIG_TARGETS[name]} |")
    return rows


def _eval_headline(evals: list[dict[str, Any]]) -> list[str]:
    rows = []
    for run, title in (("people_sim", "seeds 1-4"), ("people_sim_held_out", "seeds 9-10, held out")):
        r = find(evals, run, "seed", "all")
        if r:
            rows.append(f"| simulated scene, {title}, 20 s each (`eval --sim`): P / R, distance, temperature, speed "
                        f"RMS, heading, id switches per 100 track-s | {_f(r['precision'], 3)} / {_f(r['recall'], 3)}, "
                        f"{_f(100 * r['distance_median_err_m'], 1)} cm, {_f(r['temperature_median_err_c'], 3)} °C, "
                        f"{_f(r['speed_rms_err_mps'], 3)} m/s, {_f(r['heading_mean_err_rad'], 3)} rad, "
                        f"{_f(r['id_switches_per_100_track_s'], 2)} | P, R ≥ 0.95; 5 cm; 0.5 °C; 0.15 m/s; paper "
                        "0.146 rad; ≤ 1 |")
    rows += _detection_rows(evals)
    g = find(evals, "gtrack", "count_agreement")
    if g:
        rows.append(f"| radar-only on TI's recording through a replay (`eval-gtrack`): count agreement with gtrack, "
                    f"position difference | {_f(100 * g['count_agreement'], 1)} % of {g['frames']} frames, "
                    f"{_f(100 * g['position_median_diff_m'], 1)} cm | ≥ 90 %, ≤ 30 cm |")
    trk = find(evals, "tracking", "trackers")
    if trk:
        def mi(m: dict[str, float]) -> str:
            return f"{m['mota']:.3f} / {m['idf1']:.3f} / {_f(m.get('hota'), 3)}"

        peers = ", ".join(f"{name} {mi(m)}" for name, m in trk["trackers"].items() if name != "fusewatch")
        rows.append(f"| tracking MOTA / IDF1 / HOTA | {mi(trk['trackers']['fusewatch'])} | on the same detections: {peers} |")
    legs = find(evals, "laser", "recall")
    if legs:
        rows.append(f"| legs in the real leg_tracker scans (`eval-laser`): recall / precision | {_f(legs['recall'], 3)} / "
                    f"{_f(legs['precision'], 3)} of {legs['annotated_legs']} legs | geometry alone, a baseline |")
    breathing = find(evals, "radar", "recording", "bgt60_person_breathing")
    if breathing:
        rows.append(f"| radar on the real BGT60 person recording (`eval-radar`): frames with a target, range, chain | "
                    f"{_f(breathing['frames_with_target'], 3)}, {_f(breathing['median_range_m'], 2)} m (the mover: "
                    f"{_f(breathing['moving_energy_peak_m'], 3)} m), {_f(breathing['chain_ms_per_frame'], 2)} ms a frame "
                    "| paper 4 ms |")
    veg = find(evals, "terrain_omni", "summary")
    if veg:
        m, t = veg["summary"]["MNDVI"], veg["summary"]["TRF"]
        rows.append(f"| vegetation TP / FP rate, MNDVI → TRF (omni, held-out scenes) | {m['tpr']:.3f} / {m['fpr']:.3f} → "
                    f"{t['tpr']:.3f} / {t['fpr']:.3f} | paper 0.867 / 0.325 → 0.752 / 0.118 |")
    return rows


def update_readme(readme: Path, table: list[str]) -> bool:
    """Put the table between the README's markers (nothing happens without them)."""
    if not readme.exists():
        return False
    text = readme.read_text()
    a, b = text.find(BEGIN), text.find(END)
    if a < 0 or b < a:
        return False
    readme.write_text(text[: a + len(BEGIN)] + "\n" + "\n".join(table) + "\n" + text[b:])
    return True


def write_report(out: Path = OUT, report: Path = REPORT, readme: Path = README) -> None:
    out.mkdir(parents=True, exist_ok=True)
    bench, evals = _load(out, "bench"), _load(out, "eval") + _load(out, "eval_live")
    plots = make_plots(out, bench, evals)
    m = machine()
    lines = ["# fusewatch: measured figures", "",
             "Written by `make bench` and `make eval` (bench/report.py) from the JSON lines they keep in "
             "docs/report/; nothing here is typed by hand.", "",
             f"- machine: {m['cpu']}, {m['cores']} cores; {m['system']}; Python {m['python']}",
             "- packages: " + ", ".join(f"{k} {v}" for k, v in m["packages"].items()),
             f"- git revision: {m['git']}", ""]
    lines += bench_section(bench, plots) if bench else ["## Benchmarks", "", "Not run yet: `make bench`.", ""]
    lines += eval_section(evals, plots) if evals else ["## Evaluations", "", "Not run yet: `make eval`.", ""]
    lines += long_checks(out)
    report.write_text("\n".join(lines) + "\n")
    print(f"wrote {report}", file=sys.stderr)
    table = headline(bench, evals)
    if table and update_readme(readme, table):
        print(f"updated the figures table of {readme}", file=sys.stderr)


def _soak_lines(path: Path) -> list[str]:
    if not path.exists():
        return ["- soak: not run yet (`make soak`)"]
    s = json.loads(path.read_text())
    first, last = s["people_p99_ms_first_last"]
    rates = s.get("people_rate_hz_first_last")
    rate = f"people {rates[0]} → {rates[1]} messages/s and " if rates else "people "
    lines = [f"- soak, {s['minutes']:.0f} min, {s['samples']} samples: PSS slope per process (target ≤ 2 MB/h; after "
             f"the first fifth) and first → last counts; {rate}p99 {first} → {last} ms, "
             f"first sixth → last (within 10 %: {s['p99_within_10pc']}); {s['files']} rotated files, "
             f"{len(s['files_not_opening'])} not opening in mcap's seeking reader; exit {s['exit']}", "",
             "| process | PSS first → last (MB) | slope (MB/h) | its private pages' slope (MB/h) | fds | threads | "
             "sockets |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, p in s["processes"].items():
        pair = {k: "{} → {}".format(*p[f"{k}_first_last"]) for k in ("fds", "threads", "sockets")}
        lines.append(f"| {name} | {p['pss_first_mb']} → {p['pss_last_mb']} | {p['pss_slope_mb_per_h']} "
                     f"| {p.get('private_slope_mb_per_h', '–')} | {pair['fds']} | {pair['threads']} | {pair['sockets']} |")
    return [*lines, ""]


def long_checks(out: Path = OUT) -> list[str]:
    """`make chaos` and `make arm64-check`, from the JSON each leaves in docs/report/."""
    lines = ["## Long checks (`make chaos`, `make soak`, `make arm64-check`; not in CI)", ""]
    chaos, arm = out / "chaos.json", out / "arm64.json"
    lines += _soak_lines(out / "soak.json")
    if chaos.exists():
        c = json.loads(chaos.read_text())
        kinds = ", ".join(f"{n} {k}" for k, n in c["by_kind"].items())
        lines += [f"- chaos, {c['seconds'] / 60:.0f} min, seed {c['seed']}: {c['faults']} faults ({kinds}); people in "
                  f"{100 * c['people_seconds_share']:.1f} % of the seconds on the robot (target ≥ 97 %), worst gap "
                  f"{c['worst_gap_s']:.1f} s; through the router {100 * c['fleet_people_seconds_share']:.1f} % "
                  f"(it was down {c['router_down_s']:.0f} s); given up on: {', '.join(c['gave_up']) or 'none'}; "
                  f"crash loops: {', '.join(c['crashloops']) or 'none'}; SIGTERM: exit {c['exit']} in "
                  f"{c['stop_s']:.1f} s, {c['left_running']} processes left"]
    else:
        lines += ["- chaos: not run yet (`make chaos`)"]
    if arm.exists():
        a = json.loads(arm.read_text())
        lines += [f"- arm64 ({a['arch']}, Debian bookworm's Python {a['python']} under qemu-user-static): "
                  f"deploy/install.sh {a['install_s']} s, `fusewatch doctor` exit {a['doctor_exit']}, "
                  f"{a['people_messages']} people messages in {a['run_s']} s of `fusewatch run` (emulated: "
                  f"slow, so a count, not a rate); {a['total_s']} s in all (debootstrap {a['debootstrap_s']} s, "
                  "0 when its root was kept)"]
    else:
        lines += ["- arm64: not run yet (`make arm64-check`, as root)"]
    return [*lines, ""]


KINDS = {"bench": BENCH_RUNS, "eval": EVAL_RUNS, "eval_live": EVAL_LIVE_RUNS}


def main(argv: list[str]) -> int:
    what = (argv[0] if argv else "write").replace("-", "_")
    if what in KINDS:
        run_all(what, KINDS[what], argv[1:] or None)
    elif what != "write":
        print("usage: python -m bench.report bench|eval|eval-live [RUN ...] | write", file=sys.stderr)
        return 2
    write_report()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
