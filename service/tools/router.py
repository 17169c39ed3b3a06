"""``fusewatch router``: a Zenoh router in a Python process, the meeting point of a fleet.

Robots run ``fusewatch run --robot NAME --connect tcp/ROUTER:7446``; anyone connected to the
router sees every robot's keys (``fusewatch/*/people``) and can query them all at once.
For a fleet that runs the Rust ``zenohd`` instead, deploy/zenoh-router.json5 is its configuration.
"""

from __future__ import annotations

import argparse
import signal
import threading

DEFAULT_LISTEN = "tcp/0.0.0.0:7446"


def cmd_router(args: argparse.Namespace) -> int:
    import zenoh

    from service.bus import zenoh_config

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    conf = zenoh_config("router", listen=args.listen or [DEFAULT_LISTEN], connect=args.connect or [],
                        multicast=args.multicast)
    zenoh.init_log_from_env_or("error")
    with zenoh.open(conf) as session:
        print(f"fusewatch router {session.zid()} listening on {', '.join(args.listen or [DEFAULT_LISTEN])}", flush=True)
        while not stop.wait(1.0):
            pass
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("router", help="run a Zenoh router for a fleet")
    p.add_argument("--listen", "-l", action="append", metavar="ENDPOINT", help=f"default {DEFAULT_LISTEN}")
    p.add_argument("--connect", "-e", action="append", metavar="ENDPOINT", help="other routers to join")
    p.add_argument("--multicast", action="store_true", help="multicast scouting (off by default)")
    p.set_defaults(func=cmd_router)



