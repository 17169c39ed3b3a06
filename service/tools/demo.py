"""``fusewatch demo``: the whole pipeline on the simulated scene, the dashboard, and where to look."""

from __future__ import annotations

import argparse
import signal
import subprocess
import time

from service.arguments import add_bus_args, config_from_args
from service.runtime.children import start_fusewatch


def cmd_demo(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    endpoint = cfg.zenoh.listen[0]
    common = (["--config", args.config] if args.config else []) + (["--robot", args.robot] if args.robot else [])
    run = start_fusewatch("run", *common)
    dash = start_fusewatch("dash", "--port", str(args.port), "--connect", endpoint, *common)
    r = cfg.robot
    print(f"""
fusewatch demo: robot {r!r} on the simulated scene ({cfg.sim.scenario}, seed {cfg.sim.seed})
  dashboard   http://127.0.0.1:{args.port}/
  zenoh       {endpoint}
  keys        fusewatch/{r}/people   fusewatch/{r}/radar/targets   fusewatch/{r}/fused/rgbd0
              fusewatch/{r}/sim/truth   fusewatch/{r}/health/*
  try         fusewatch status            fusewatch query 'fusewatch/*/q/people'
              fusewatch record --out demo.mcap --duration 10 people raw/thermal/** sim/truth
Ctrl-C stops everything.
""", flush=True)
    stop = False

    def on_signal(signum: int, _frame: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    t0 = time.monotonic()
    while not stop and run.poll() is None:
        if args.duration and time.monotonic() - t0 >= args.duration:
            break
        time.sleep(0.2)
    for p in (dash, run):
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in (dash, run):
        try:
            p.wait(timeout=8)
        except subprocess.TimeoutExpired:
            p.kill()
    return 0 if run.returncode in (0, None, -signal.SIGTERM) else int(run.returncode or 1)


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("demo", help="run the simulated pipeline and the dashboard")
    add_bus_args(p)
    p.add_argument("--port", type=int, default=8080, help="dashboard port")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.set_defaults(func=cmd_demo)
