"""``fusewatch eval-terrain``: vegetation found by MNDVI alone and by TRF against labelled masks,
in the form of the paper's Table VIII and Figs. 13-14 (true- and false-positive rates per image,
FP/TP and its peak), and with ``--roc`` the ROC of Figs. 15-16 over the index threshold. On a
folder of labelled pairs, or ``--sim`` on the simulated terrain scene (``--write DIR`` saves those
pairs as such a folder)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from service.errors import FusewatchError

if TYPE_CHECKING:
    from service.evaluate.terrain import LabelledPair
    from service.terrain.analyze import TerrainAnalyzer

ROC_THRESHOLDS = (-0.2, -0.1, 0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)


def _pairs(args: argparse.Namespace, overrides: dict[str, Any]) -> tuple[list[LabelledPair], TerrainAnalyzer]:
    """The labelled pairs (the simulator's scenes, or a folder's) and the analyser that scores them."""
    from service.config.workers import TerrainWorker
    from service.evaluate.terrain import read_pairs, sim_pairs, write_pair
    from service.terrain.analyze import TerrainAnalyzer

    if args.sim:
        scored = list(sim_pairs(args.view, args.seeds, overrides))
        pairs, analyzer = [p for p, _ in scored], scored[-1][1]
        if args.write:
            out = Path(args.write)
            out.mkdir(parents=True, exist_ok=True)
            for p in pairs:
                write_pair(out, p, analyzer)
            print(f"wrote {len(pairs)} labelled pairs to {out}", flush=True)
        return pairs, analyzer
    if args.dataset is None:
        raise FusewatchError("give a folder of NAME_rgb.png, NAME_ir.png and NAME_mask.png, or --sim")
    folder = Path(args.dataset)
    if not folder.is_dir():
        raise FusewatchError(f"{folder}: no such folder")
    analyzer = TerrainAnalyzer(TerrainWorker.model_validate(overrides))
    pairs = list(read_pairs(folder, analyzer))
    if not pairs:
        raise FusewatchError(f"{folder}: no NAME_rgb.png with NAME_ir.png and NAME_mask.png")
    return pairs, analyzer


def _print_rows(rows: list[tuple[str, Any, Any]], table: dict[str, dict[str, float]], as_json: bool) -> None:
    if as_json:
        for name, m, t in rows:
            print(json.dumps({"image": name, "mndvi": {"tpr": m.tpr, "fpr": m.fpr, "fp_per_tp": m.fp_per_tp},
                              "trf": {"tpr": t.tpr, "fpr": t.fpr, "fp_per_tp": t.fp_per_tp}}))
        print(json.dumps({"summary": table}))
        return
    print(f"{'image':<24}{'MNDVI TP %':>11}{'FP %':>7}{'FP/TP':>7}   {'TRF TP %':>9}{'FP %':>7}{'FP/TP':>7}")
    for name, m, t in rows:
        print(f"{name:<24}{100 * m.tpr:>11.1f}{100 * m.fpr:>7.1f}{m.fp_per_tp:>7.3f}   "
              f"{100 * t.tpr:>9.1f}{100 * t.fpr:>7.1f}{t.fp_per_tp:>7.3f}")
    print(f"\n{'':<8}{'images':>7}{'TP %':>8}{'FP %':>8}{'FP/TP':>8}{'peak FP/TP':>12}   (Table VIII)")
    for method, s in table.items():
        print(f"{method:<8}{s['images']:>7}{100 * s['tpr']:>8.2f}{100 * s['fpr']:>8.2f}{s['fp_per_tp']:>8.4f}"
              f"{s['peak_fp_per_tp']:>12.4f}")


def _print_roc(pairs: list[LabelledPair], analyzer: TerrainAnalyzer, as_json: bool) -> None:
    from service.evaluate.terrain import score_pairs, summary
    from service.terrain.analyze import TerrainAnalyzer

    points: list[tuple[float, dict[str, float], dict[str, float]]] = []
    for th in ROC_THRESHOLDS:
        swept = score_pairs(pairs, TerrainAnalyzer(analyzer.cfg.model_copy(update={"index_threshold": th})))
        points.append((th, summary([x for _, x, _ in swept]), summary([y for _, _, y in swept])))
    if as_json:
        print(json.dumps({"roc": [{"threshold": th, "mndvi": [mn["fpr"], mn["tpr"]], "trf": [tr["fpr"], tr["tpr"]]}
                                  for th, mn, tr in points]}))
        return
    print("\nROC over the index threshold (FPR, TPR), Figs. 15-16")
    for th, mn, tr in points:
        print(f"  {th:>5.2f}  MNDVI ({mn['fpr']:.3f}, {mn['tpr']:.3f})  TRF ({tr['fpr']:.3f}, {tr['tpr']:.3f})")


def cmd_eval_terrain(args: argparse.Namespace) -> int:
    from service.evaluate.terrain import score_pairs, summary

    overrides = {k: v for k, v in (("index_threshold", args.threshold), ("method", args.method),
                                   ("fusion", args.fusion)) if v is not None}
    pairs, analyzer = _pairs(args, overrides)
    rows = score_pairs(pairs, analyzer)
    _print_rows(rows, {"MNDVI": summary([m for _, m, _ in rows]), "TRF": summary([t for _, _, t in rows])}, args.json)
    if args.roc:
        _print_roc(pairs, analyzer, args.json)
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    e = sub.add_parser("eval-terrain", help="MNDVI and TRF vegetation against labelled masks (Table VIII, Figs. 13-16)")
    e.add_argument("dataset", nargs="?", help="a folder of NAME_rgb.png, NAME_ir.png, NAME_mask.png [, NAME_valid.png]")
    e.add_argument("--sim", action="store_true", help="score on the simulated terrain scene instead")
    e.add_argument("--view", choices=["omni", "camera"], default="omni", help="with --sim: mirror cameras or ordinary ones")
    e.add_argument("--seeds", type=int, nargs="+", default=list(range(100, 110)), help="with --sim: scenes to score")
    e.add_argument("--write", metavar="DIR", help="with --sim: also write the labelled pairs to DIR")
    e.add_argument("--threshold", type=float, help="MNDVI threshold (default: the terrain worker's)")
    e.add_argument("--method", choices=["otsu", "triangle", "multi", "genetic"], help="IR region thresholds")
    e.add_argument("--fusion", choices=["vegetation", "nonvegetation"], help="fuse with which thermal region")
    e.add_argument("--roc", action="store_true", help="also sweep the index threshold (ROC)")
    e.add_argument("--json", action="store_true", help="one JSON line per image, then the summary")
    e.set_defaults(func=cmd_eval_terrain)
