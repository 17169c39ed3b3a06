"""``fusewatch eval-tracking``: MOTA, IDF1 and identity switches (py-motmetrics) and HOTA
(TrackEval) of fusewatch's tracker and of motpy and norfair on the same detections, on the
simulated scenes. norfair and TrackEval are scored when installed (`make` installs them; see
pyproject.toml), and said to be missing when not."""

from __future__ import annotations

import argparse
import json

from service.errors import FusewatchError


def cmd_eval_tracking(args: argparse.Namespace) -> int:
    from service.evaluate.tracking import have, tracking_run

    missing = [m for m in ("motmetrics", "motpy") if not have(m)]
    if missing:
        raise FusewatchError(f"eval-tracking needs {', '.join(missing)}: pip install 'fusewatch[eval]'")
    not_run = {m: INSTALL for m in ("norfair", "trackeval") if not have(m)}
    table = tracking_run(args.seeds, args.seconds, args.scenario)
    if args.json:
        print(json.dumps({"seeds": args.seeds, "seconds": args.seconds, "scenario": args.scenario, "trackers": table,
                          "not_run": not_run}))
        return 0
    print(f"{'tracker':<11}{'MOTA':>7}{'IDF1':>7}{'HOTA':>7}{'ID sw':>7}{'prec':>7}{'recall':>7}   ({len(args.seeds)} "
          f"scenes x {args.seconds:.0f} s, every person in view)")
    for name, m in table.items():
        hota = f"{m['hota']:>7.3f}" if "hota" in m else f"{'-':>7}"
        print(f"{name:<11}{m['mota']:>7.3f}{m['idf1']:>7.3f}{hota}{int(m['num_switches']):>7d}{m['precision']:>7.3f}"
              f"{m['recall']:>7.3f}")
    for module, how in not_run.items():
        print(f"{module}: not installed, not scored ({how})")
    return 0


# norfair's metadata pins numpy < 2 (its code runs on numpy 2) and TrackEval's asks for the GUI
# build of OpenCV, which would shadow opencv-python-headless: both go in without their metadata.
INSTALL = "pip install --no-deps norfair==2.3.0 filterpy==2.0.0 trackeval==1.3.0"


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    e = sub.add_parser("eval-tracking", help="MOTA / IDF1 of fusewatch's tracker beside motpy on the same detections")
    e.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    e.add_argument("--seconds", type=float, default=30.0)
    e.add_argument("--scenario", default="default", help="default, dark, glass, far")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_eval_tracking)
