"""``fusewatch eval-radar``: the radar chain on the real recordings in ../shared/data, against what
each SOURCE.md says of its scene: targets found, ranges, frame rate, time per frame."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from service.errors import FusewatchError
from service.shared_files import DATA

DEFAULT = DATA


def cmd_eval_radar(args: argparse.Namespace) -> int:
    from service.evaluate.radar import evaluate

    rows = evaluate(Path(args.data))
    if not rows:
        raise FusewatchError(f"{args.data}: none of the radar recordings (radar_bgt60tr13c_*, radar_ti_openradar_adc)")
    for r in rows:
        print(json.dumps(r) if args.json else "  ".join(f"{k} {v}" for k, v in r.items()), flush=True)
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    e = sub.add_parser("eval-radar", help="the radar chain on the real recordings, against their SOURCE.md")
    e.add_argument("data", nargs="?", default=str(DEFAULT), help="the folder holding the recordings")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_eval_radar)
