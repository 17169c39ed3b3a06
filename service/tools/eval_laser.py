"""``fusewatch eval-laser [DIR]``: legs found in the leg_tracker laser recordings against their
annotations (precision inside the annotated box, recall), and false legs in the empty rooms."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from service.errors import FusewatchError
from service.shared_files import DATA

DEFAULT = DATA / "laser_leg_tracker" / "training_scans_res0.33"


def cmd_eval_laser(args: argparse.Namespace) -> int:
    from service.evaluate.laser import evaluate

    root = Path(args.dataset)
    if not (root / "positive_extracted").is_dir():
        raise FusewatchError(f"{root}: no positive_extracted/ (the leg_tracker recordings converted: *_scans.npz with "
                             "*_leg_clusters.json)")
    result = evaluate(root)
    if args.json:
        print(json.dumps(result))
        return 0
    for f in result["files"]:  # type: ignore[attr-defined]
        print(f"{f['name']:<24} scans {f['scans']:>4}  legs {f['annotated_legs']:>4}  P {f['precision']:.3f}  "
              f"R {f['recall']:.3f}")
    print(f"{'all':<24} legs {result['annotated_legs']}  P {result['precision']}  R {result['recall']}")
    for n in result["negative"]:  # type: ignore[attr-defined]
        print(f"empty rooms: {n['scans']} scans, {n['false_legs_per_scan']:.2f} false legs and "
              f"{n['false_people_per_scan']:.2f} false people a scan")
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    e = sub.add_parser("eval-laser", help="legs found in real laser scans against their annotations")
    e.add_argument("dataset", nargs="?", default=str(DEFAULT))
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_eval_laser)
