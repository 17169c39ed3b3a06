"""``fusewatch record --out FILE.mcap [KEY...]``: write live messages to MCAP until stopped."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING

import msgpack
import zenoh

from service.arguments import add_bus_args, tool_process
from service.config import FusewatchConfig
from service.errors import FusewatchError

if TYPE_CHECKING:
    from service.recording import Recorder, RotatingRecorder
    from service.ros2.bag import BagRecorder

DEFAULT_KEYS = ["raw/**", "fused/**", "radar/**", "people", "obstacles", "sim/truth", "health/*"]


def _schema_of(payload: bytes) -> str:
    try:
        doc = msgpack.unpackb(payload, raw=False)
        return str(doc.get("schema", "")) if isinstance(doc, dict) else ""
    except Exception:
        return ""


def cmd_record(args: argparse.Namespace) -> int:
    from service.recording import RotatingRecorder, recover

    if args.recover:
        src = Path(args.recover)
        if not src.is_file():
            raise FusewatchError(f"{src}: no such recording")
        n = recover(src, Path(args.out) if args.out else src)
        print(f"{args.out or src}: rewritten whole, {n} messages", file=sys.stderr)
        return 0
    if not args.out:
        raise FusewatchError("give --out FILE.mcap (or --recover FILE)")
    # a file-size limit (ulimit -f) then fails the write with EFBIG, handled below, instead of
    # killing the recorder with SIGXFSZ and leaving the file without its end
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    node_cm = tool_process(args, "recorder")
    keys = args.keys or DEFAULT_KEYS
    queue: deque[tuple[str, bytes, int]] = deque()
    lock = threading.Condition()

    def on_sample(sample: zenoh.Sample) -> None:
        with lock:
            queue.append((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))
            lock.notify()

    out = Path(args.out)
    rotating = bool(args.rotate_mb or args.rotate_s)
    with node_cm as node:
        robot = node.cfg.robot if args.robot or args.config else "*"
        rec = _recorder(args, out, rotating, node.cfg, robot)
        subs = [node.bus.session.declare_subscriber(k if k.startswith("fusewatch/") else f"fusewatch/{robot}/{k}", on_sample)
                for k in keys]
        try:
            _write_until_stopped(node.stop, queue, lock, rec, out, args)
        finally:
            for s in subs:
                s.undeclare()
            try:
                rec.close()
            except OSError:
                pass  # no room for the footer: what was written replays, --recover rewrites it whole
    where = f"{len(rec.files)} files {rec.files[0]} .. {rec.files[-1].name}" if isinstance(rec, RotatingRecorder) else out
    print(f"\nwrote {rec.count} messages ({rec.bytes / 1e6:.1f} MB) to {where}", file=sys.stderr)
    return 0


def _recorder(args: argparse.Namespace, out: Path, rotating: bool, cfg: FusewatchConfig,
              robot: str) -> Recorder | RotatingRecorder | BagRecorder:
    from service.recording import Recorder, RotatingRecorder
    from service.ros2.bag import BagRecorder

    if args.ros2:
        if robot == "*":
            raise FusewatchError("--ros2 records one robot: give --robot NAME (or --config)")
        return BagRecorder(out, cfg, robot)
    if rotating:
        return RotatingRecorder(out, int(args.rotate_mb * 1e6), args.rotate_s or 0.0, args.keep, compress=args.compress)
    return Recorder(out, compress=args.compress)


def _write_until_stopped(stop: threading.Event, queue: deque[tuple[str, bytes, int]], lock: threading.Condition,
                         rec: Recorder | RotatingRecorder | BagRecorder, out: Path, args: argparse.Namespace) -> None:
    """Move what the subscribers queued into the recording until stopped or --duration is up."""
    start = time.monotonic()
    last_print = start
    while not stop.is_set():
        if args.duration and time.monotonic() - start >= args.duration:
            break
        with lock:
            if not queue:
                lock.wait(0.2)
            items = list(queue)
            queue.clear()
        try:
            for key, payload, t in items:
                rec.add(key, _schema_of(payload), payload, t, t)
        except OSError as exc:  # a full disk or a file-size limit: stop, say so; the service goes on
            raise FusewatchError(f"cannot write {out}: {exc.strerror or exc}; stopped after {rec.count} "
                                 "messages (they replay; `fusewatch record --recover FILE` closes the file)") from None
        now = time.monotonic()
        if now - last_print >= 1.0 and not args.quiet:
            last_print = now
            print(f"\rrecording {out}: {rec.count} messages, {rec.count / (now - start):.0f}/s, "
                  f"{rec.bytes / 1e6:.1f} MB", end="", file=sys.stderr, flush=True)


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("record", help="record messages to an MCAP file")
    add_bus_args(p)
    p.add_argument("--out", "-o", metavar="FILE.mcap", help="where to write (with --recover: where the whole copy goes)")
    p.add_argument("keys", nargs="*", metavar="KEY", help=f"key suffixes or expressions (default: {' '.join(DEFAULT_KEYS)})")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--compress", action="store_true", help="zstd chunks (smaller; a kill loses the open chunk)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--rotate-mb", type=float, default=0.0, help="start a new file after this many MB (FILE-0001.mcap...)")
    p.add_argument("--rotate-s", type=float, default=0.0, help="start a new file after this many seconds")
    p.add_argument("--keep", type=int, default=0, help="with rotation: keep only the newest N files")
    p.add_argument("--recover", metavar="FILE", help="rewrite a recording cut by a kill whole (footer, index)")
    p.add_argument("--ros2", action="store_true", help="write a rosbag2 folder OUT (MCAP, ROS 2 messages) for ros2 bag "
                                                       "play and Foxglove, of one robot (--robot)")
    p.set_defaults(func=cmd_record)
