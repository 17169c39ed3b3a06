"""``fusewatch router``: a Zenoh router in a Python process, the meeting point of a fleet.

Robots run ``fusewatch run --robot NAME --connect tcp/ROUTER:7446``; anyone connected to the
router sees every robot's keys (``fusewatch/*/people``) and can query them all at once.
For a fleet that runs the Rust ``zenohd`` instead, deploy/zenoh-router.json5 is its configuration.
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
from pathlib import Path

from service.errors import FusewatchError

DEFAULT_LISTEN = "tcp/0.0.0.0:7446"
DEFAULT_TLS_LISTEN = "tls/0.0.0.0:7446"


def cmd_router(args: argparse.Namespace) -> int:
    import zenoh

    from service.bus import zenoh_config

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    listen = args.listen or [DEFAULT_TLS_LISTEN if args.tls else DEFAULT_LISTEN]
    if args.tls:
        from service.fleet.access import router_config

        taken = sorted(set(args.fleet or []) & set(args.robot or []))
        if taken:
            raise FusewatchError(f"--fleet {', '.join(taken)}: also given as --robot; the fleet's server has its own name")
        doc = router_config(Path(args.tls), listen, args.robot or [], args.viewer or [], fleets=args.fleet or [])
        if args.write:
            Path(args.write).write_text(json.dumps(doc, indent=2) + "\n")
            print(f"wrote {args.write}: run it with `zenohd -c {args.write}`")
            return 0
        conf = zenoh.Config.from_json5(json.dumps(doc))
        if args.connect:
            conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    else:
        conf = zenoh_config("router", listen=listen, connect=args.connect or [], multicast=args.multicast)
    zenoh.init_log_from_env_or("error")
    with zenoh.open(conf) as session:
        print(f"fusewatch router {session.zid()} listening on {', '.join(listen)}", flush=True)
        while not stop.wait(1.0):
            pass
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("router", help="run a Zenoh router for a fleet")
    p.add_argument("--listen", "-l", action="append", metavar="ENDPOINT", help=f"default {DEFAULT_LISTEN}")
    p.add_argument("--connect", "-e", action="append", metavar="ENDPOINT", help="other routers to join")
    p.add_argument("--multicast", action="store_true", help="multicast scouting (off by default)")
    p.add_argument("--tls", metavar="CERTS_DIR", help="TLS with mutual authentication and access control, "
                   "with router.crt/key and ca.crt from `fusewatch certs` in CERTS_DIR")
    p.add_argument("--robot", action="append", metavar="NAME", help="with --tls: a robot of the fleet (repeatable)")
    p.add_argument("--viewer", action="append", metavar="NAME", help="with --tls: a viewer's certificate name (repeatable)")
    p.add_argument("--fleet", action="append", metavar="NAME", help="with --tls: the fleet server's certificate name "
                                                                   "(`fusewatch fleet`; it publishes under fusewatch/NAME/)")
    p.add_argument("--write", metavar="FILE.json5", help="with --tls: write the configuration for zenohd instead")
    p.set_defaults(func=cmd_router)



