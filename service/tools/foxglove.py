"""``fusewatch foxglove``: open the live system in Foxglove, or convert a recording for it.

    fusewatch foxglove [--port 8765]             live: ws://127.0.0.1:8765 in Foxglove
    fusewatch foxglove --convert in.mcap out.mcap   a `fusewatch record` file as Foxglove MCAP
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from service.arguments import add_bus_args, tool_process


def convert_recording(src: Path, dst: Path) -> int:
    import foxglove

    from schemas import SchemaError, decode
    from service import keys
    from service.foxglove.bridge import FoxgloveSink
    from service.recording import read_recording

    ctx = foxglove.Context()
    n = 0
    with foxglove.open_mcap(str(dst), allow_overwrite=True, context=ctx):
        sink = FoxgloveSink(ctx)
        for rec in read_recording(src):
            try:
                env = decode(rec.payload)
            except SchemaError:
                continue
            n += sink.log(keys.robot_of(rec.key), env, rec.log_time_ns)
    return n


def cmd_foxglove(args: argparse.Namespace) -> int:
    if args.convert:
        src, dst = (Path(p) for p in args.convert)
        n = convert_recording(src, dst)
        print(f"wrote {n} Foxglove messages to {dst}", file=sys.stderr)
        return 0
    import foxglove

    from schemas import Envelope
    from service import keys
    from service.foxglove.bridge import FoxgloveSink

    server = foxglove.start_server(host=args.host, port=args.port, name="fusewatch")
    sink = FoxgloveSink()
    with tool_process(args, "foxglove") as node:
        # Rings, not callbacks: converting a fused frame to JPEG must not run in Zenoh's thread,
        # and a slow viewer skips frames instead of queueing them.
        for k, depth in (("people", 8), ("fused/*", 1), ("radar/targets", 4), ("raw/laser/*", 2)):
            node.bus.subscribe(f"fusewatch/*/{k}", None, depth=depth, absolute=True)
        print(f"fusewatch foxglove: open ws://{args.host}:{args.port} in Foxglove", flush=True)
        while not node.stop.is_set():
            for ev in node.bus.events(timeout=0.5):
                sink.log(keys.robot_of(ev.key), Envelope(ev.body.SCHEMA, ev.header, ev.body))
    server.stop()
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("foxglove", help="Foxglove bridge (live) or recording converter")
    add_bus_args(p)
    p.add_argument("--port", type=int, default=8765)
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--convert", nargs=2, metavar=("IN.mcap", "OUT.mcap"))
    p.set_defaults(func=cmd_foxglove)
