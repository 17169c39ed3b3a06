"""``fusewatch detect`` (images -> people JSON) and ``fusewatch eval`` (a labelled dataset -> Table 4)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from service.detect.detectors.detections import Detections, ImageDetector
from service.errors import FusewatchError
from service.progress import progress
from service.shared_files import REFERENCE_MODEL

DEFAULT_MODEL = REFERENCE_MODEL
TILES_HELP = "also detect on an NxN grid of tiles (small people)"
TTA_HELP = "test-time augmentation: also the mirror image, boxes fused (WBF)"


def _detector(model: str | None, threshold: float, tta: str | None = None) -> ImageDetector:
    from service.detect.detectors.hog import HogDetector
    from service.detect.detectors.onnx import OnnxDetector
    from service.detect.detectors.tta import FlipAveraged

    det: ImageDetector = OnnxDetector(model, score_threshold=threshold) if model else HogDetector(score_threshold=threshold)
    return FlipAveraged(det) if tta == "flip" else det


def _read(path: str | None) -> np.ndarray | None:
    if path is None:
        return None
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise FusewatchError(f"{path}: cannot read the image")
    return img


def cmd_detect(args: argparse.Namespace) -> int:
    from service.evaluate.dataset import OPERATING, run_input

    vis, ir = _read(args.visible), _read(args.thermal)
    if args.input != "rgb" and ir is None:
        raise FusewatchError(f"--input {args.input} needs --thermal")
    det = run_input(_detector(args.model, args.threshold, args.tta), args.input, vis, ir, args.tiles)
    people = [{"bbox": [round(float(v), 1) for v in b], "confidence": round(float(s), 4)}
              for b, s in zip(det.boxes, det.scores) if s >= max(args.threshold, OPERATING if not args.all else 0)]
    if args.json:
        print(json.dumps({"people": people}))
    else:
        for p in people:
            print(f"person {p['confidence']:.2f} at {p['bbox']}")
    return 0


def cmd_eval_sim(args: argparse.Namespace) -> int:
    """The people record on the simulated scene, scored against its truth, per seed and over all."""
    from service.config import SimScene
    from service.evaluate.scoring import Score
    from service.evaluate.sim_run import score_scene

    if args.rig:
        return cmd_eval_rig(args)
    if args.live:
        raise FusewatchError("--live runs a rig through real processes: give --rig deploy/rigs/NAME.toml")
    total = Score()
    frames = int(args.seconds * 30)
    min_visible = 0.8 if args.min_visible is None else args.min_visible
    for seed in progress(args.seeds, "scenes"):
        s = score_scene(SimScene(scenario=args.scenario, seed=seed), frames, min_visible=min_visible,
                        speed_min_age_s=args.speed_from_age)
        total.add(s)
        _print_row({"scenario": args.scenario, "seed": seed, **s.summary()}, args.json)
    _print_row({"scenario": args.scenario, "seed": "all", **total.summary()}, args.json)
    return 0


def cmd_eval_rig(args: argparse.Namespace) -> int:
    """A rig's configuration on the simulated scene, every process's step on one clock, scored
    by the same scoring for every rig."""
    from service.config import load_config
    from service.evaluate.rig_run import score_rig
    from service.evaluate.scoring import Score

    cfg = load_config(args.rig)
    if cfg.workers.detect.detector in ("onnx", "late") and cfg.workers.detect.model is None:
        if args.model is None:
            raise FusewatchError(f"{args.rig}: its detector ({cfg.workers.detect.detector}) needs an ONNX model: --model")
        cfg.workers.detect.model = args.model
    name = Path(args.rig).stem
    total = Score()
    min_visible = 0.5 if args.min_visible is None else args.min_visible
    frames = {"truth_frames": 0, "people_frames": 0}
    for seed in progress(args.seeds, "scenes"):
        if args.live:
            from service.evaluate.live import score_live

            run = score_live(cfg, seed, args.seconds, min_visible=min_visible, speed_min_age_s=args.speed_from_age)
            s, extra = run.score, {"truth_frames": run.truth_frames, "people_frames": run.people_frames}
            frames = {k: frames[k] + extra[k] for k in frames}
        else:
            s, extra = score_rig(cfg, seed, args.seconds, min_visible=min_visible,
                                 speed_min_age_s=args.speed_from_age), {}
        total.add(s)
        _print_row({"rig": name, "live": args.live, "seed": seed, **s.summary(), **extra}, args.json)
    _print_row({"rig": name, "live": args.live, "seed": "all", **total.summary(), **(frames if args.live else {})},
               args.json)
    return 0


def _print_row(row: dict[str, object], as_json: bool) -> None:
    print(json.dumps(row) if as_json else "  ".join(f"{k} {v}" for k, v in row.items()), flush=True)


def _print_cross_validation(by_form: dict[str, list[Detections]], truths: list[np.ndarray], folds: int,
                            as_json: bool) -> None:
    """The input form and threshold chosen by K folds of consecutive frames, scored on the fold
    left out, beside the interleaved folds' figure and the in-sample best."""
    from service.evaluate.dataset import cross_validate

    cv = cross_validate(by_form, truths, folds)  # by blocks of consecutive frames: the figure to trust
    mixed = cross_validate(by_form, truths, folds, blocks=False)
    form, th, f1 = cv.in_sample
    picks = [f"{f}@{t}" for f, t in cv.picks]
    row = {"cross_validated_f1": round(cv.f1, 3), "folds": cv.folds, "gap": cv.gap,
           "interleaved_f1": round(mixed.f1, 3), "in_sample_best": form,
           "in_sample_threshold": th, "in_sample_f1": round(f1, 3), "picks": picks}
    if as_json:
        print(json.dumps(row), flush=True)
    else:
        print(f"\ninput form and threshold chosen on {cv.folds - 1} of {cv.folds} blocks of consecutive images "
              f"({cv.gap} either side of the block left out not trained on), scored on the block left out: "
              f"F1 {cv.f1:.3f} (folds interleaved, neighbouring frames on both sides: {mixed.f1:.3f}); "
              f"the best on all images (in-sample): {form} at {th}, F1 {f1:.3f}\n"
              f"  each block chose: {', '.join(picks)}", flush=True)


def cmd_eval(args: argparse.Namespace) -> int:
    from service.config.forms import all_forms
    from service.evaluate.dataset import LOW_SCORE, run_input, samples, score

    if args.sim:
        return cmd_eval_sim(args)
    if args.live or args.rig:
        raise FusewatchError("--rig and --live score a rig on the simulated scene: give --sim")
    if args.dataset is None:
        raise FusewatchError("give a dataset folder, or --sim for the simulated scene")
    data = samples(Path(args.dataset))
    if not data:
        raise FusewatchError(f"{args.dataset}: no Annotations/*.xml with visible/ or infrared/ images")
    det = _detector(args.model, LOW_SCORE, args.tta)
    paired = [s for s in data if s.visible is not None and s.infrared is not None]
    modes = args.inputs or (["rgb", "thermal", "late"] + [f"fused:{f}" for f in all_forms()
                                                          if f.kind not in ("depth", "rgb") and str(f) != "thermal:gray"])
    rows = []
    by_form: dict[str, list[Detections]] = {}  # on the paired images, for the cross-validation
    for mode in progress(modes, "input forms"):
        use = [s for s in (data if mode == "thermal" else paired) if (mode != "thermal" or s.infrared is not None)]
        dets = [run_input(det, mode, _read(str(s.visible)) if s.visible else None, _read(str(s.infrared)), args.tiles)
                for s in use]
        if use == paired:
            by_form[mode] = dets
        pr = score(dets, [s.boxes for s in use])
        rows.append({"input": mode, "images": len(use), "precision": round(pr.precision, 3), "recall": round(pr.recall, 3),
                     "f1": round(pr.f1, 3), "ap50": round(pr.ap, 3)})
        if args.json:
            print(json.dumps({**rows[-1], "pr_curve": pr.curve}), flush=True)
        else:
            print(f"{mode:16s} images {len(use):3d}  P {pr.precision:.3f}  R {pr.recall:.3f}  F1 {pr.f1:.3f}"
                  f"  AP50 {pr.ap:.3f}", flush=True)
    if args.cv and by_form:
        _print_cross_validation(by_form, [s.boxes for s in paired], args.cv, args.json)
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("detect", help="detect people in image files")
    p.add_argument("--visible", required=True)
    p.add_argument("--thermal")
    p.add_argument("--input", default="rgb", help="rgb | thermal | fused | fused:FORM | late")
    p.add_argument("--model", default=str(DEFAULT_MODEL) if DEFAULT_MODEL.is_file() else None,
                   help="ONNX model (YOLOX, YOLOv5, YOLOv8); default HOG when none is found")
    p.add_argument("--threshold", type=float, default=0.3)
    p.add_argument("--tiles", type=int, default=1, help=TILES_HELP)
    p.add_argument("--all", action="store_true", help="print boxes below the operating threshold too")
    p.add_argument("--tta", choices=["flip"], help=TTA_HELP)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_detect)

    e = sub.add_parser("eval", help="P, R, F1 and AP50 per input form on a VOC dataset; or --sim")
    e.add_argument("dataset", nargs="?", help="a folder of Annotations/*.xml with visible/ and infrared/ images")
    e.add_argument("--sim", action="store_true", help="score the people record on the simulated scene instead")
    e.add_argument("--scenario", default="default", help="with --sim: default, dark, glass, far, empty")
    e.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6, 7, 8], help="with --sim")
    e.add_argument("--seconds", type=float, default=30.0, help="with --sim: scene length per seed")
    e.add_argument("--rig", metavar="FILE", help="with --sim: score this rig's configuration (deploy/rigs/NAME.toml), "
                                                 "every process's step on one simulated clock")
    e.add_argument("--live", action="store_true",
                   help="with --rig: run it through real processes (`fusewatch run` on its simulated sensors) and "
                        "score what a subscriber of `people` receives, SECONDS from its first people message")
    e.add_argument("--min-visible", type=float,
                   help="with --sim: people at least this visible are scored (default 0.8; with --rig 0.5, "
                        "every person half visible within the rig's range)")
    e.add_argument("--speed-from-age", type=float, default=1.0,
                   help="with --sim: speed and heading scored on tracks older than this (s; 0: from the first frame)")
    e.add_argument("--model", default=str(DEFAULT_MODEL) if DEFAULT_MODEL.is_file() else None)
    e.add_argument("--inputs", nargs="*", help="input forms to evaluate (default: all)")
    e.add_argument("--tiles", type=int, default=1, help=TILES_HELP)
    e.add_argument("--tta", choices=["flip"], help=TTA_HELP)
    e.add_argument("--cv", type=int, metavar="K", help="also choose the input form and threshold by K-fold "
                                                      "cross-validation, each fold a block of consecutive images "
                                                      "(in file-name order), and score it on the blocks left out")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_eval)
