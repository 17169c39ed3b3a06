"""``fusewatch eval-gtrack``: the radar-only rig against TI's group tracker on TI's own
people-counting recording, per frame: the person count, and the distance of matched positions."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from service.shared_files import DATA

DEFAULT = DATA / "radar_ti_gtrack_people_counting"
RIG = Path(__file__).resolve().parents[2] / "deploy" / "rigs" / "radar-only.toml"


def cmd_eval_gtrack(args: argparse.Namespace) -> int:
    from service.config import load_config
    from service.evaluate.gtrack import agreement_in_process, live_agreement, recording

    cfg = load_config(args.rig)
    root = Path(args.data)
    if args.in_process:
        row = {"live": False, **agreement_in_process(cfg, recording(root)).summary()}
    else:
        row = {"live": True, **live_agreement(cfg, root).agreement.summary()}
    print(json.dumps(row) if args.json else "  ".join(f"{k} {v}" for k, v in row.items()), flush=True)
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    e = sub.add_parser("eval-gtrack", help="the radar-only rig against TI gtrack's tracks on TI's recording: "
                                           "per-frame person count and position differences")
    e.add_argument("data", nargs="?", default=str(DEFAULT), help="the recording folder (an fHist*.mat)")
    e.add_argument("--rig", default=str(RIG), help="the rig whose radar the recording replaces")
    e.add_argument("--in-process", action="store_true",
                   help="feed the rig's steps frame by frame in this process, not through a replay and real processes")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_eval_gtrack)
