"""``fusewatch replay SOURCE``: republish an MCAP recording, or a dataset folder, as live messages."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import zenoh

from service.arguments import add_bus_args, tool_process
from service.bus import congestion
from service.runtime.process import Process


def cmd_replay(args: argparse.Namespace) -> int:
    from service.errors import FusewatchError

    src = Path(args.source)
    if not src.exists():
        raise FusewatchError(f"{src}: no such file or folder")
    with tool_process(args, "replay") as node:
        # Let subscribers' interest reach us before the first message: wait for a peer, then a beat.
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not (list(node.bus.session.info.peers_zid())
                                                   or list(node.bus.session.info.routers_zid())):
            time.sleep(0.05)
        time.sleep(0.5)
        if src.is_dir():
            from service.datasets import replay_dataset

            n = replay_dataset(node, src, args.rate or 1.0, args.fast, args.loop)
        else:
            n = replay_mcap(node, src, args.rate or 1.0, args.fast, args.loop, args.robot)
    print(f"replayed {n} messages from {src}", file=sys.stderr)
    return 0


def replay_mcap(node: Process, path: Path, rate: float, fast: bool, loop: bool, robot: str | None) -> int:
    from service.recording import read_recording

    pubs: dict[str, zenoh.Publisher] = {}
    sent = 0
    while True:
        t0_log = None
        t0_wall = time.perf_counter()
        for rec in read_recording(path):
            if node.stop.is_set():
                return sent
            if t0_log is None:
                t0_log = rec.log_time_ns
            if not fast:
                due = t0_wall + (rec.log_time_ns - t0_log) / 1e9 / rate
                while True:
                    wait = due - time.perf_counter()
                    if wait <= 0 or node.stop.is_set():
                        break
                    time.sleep(min(wait, 0.05) if wait > 0.002 else 0)  # spin the last ms for timing
            key = rec.key
            if robot:
                parts = key.split("/")
                if len(parts) > 2:
                    parts[1] = robot
                    key = "/".join(parts)
            pub = pubs.get(key)
            if pub is None:
                pub = pubs[key] = node.bus.session.declare_publisher(key, congestion_control=congestion(fast))
            pub.put(rec.payload)
            sent += 1
        if not loop or sent == 0:
            return sent


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("replay", help="republish an MCAP recording, or a dataset folder on the keys the workers read "
                                      "(raw/rgbd/<workers.fusion.rgbd>, raw/thermal/..., raw/radar/<workers.radar.radar>)")
    add_bus_args(p)
    p.add_argument("source", metavar="FILE.mcap|DIR")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--rate", type=float, help="playback speed factor (default 1)")
    g.add_argument("--fast", action="store_true", help="as fast as the subscribers take them (nothing is dropped)")
    p.add_argument("--loop", action="store_true")
    p.set_defaults(func=cmd_replay)
