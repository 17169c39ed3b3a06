"""``fusewatch dash``: the live web dashboard."""

from __future__ import annotations

import argparse
import os

from service.arguments import add_bus_args, tool_process


def cmd_dash(args: argparse.Namespace) -> int:
    from service.dash.server import run_dash

    with tool_process(args, "dash") as node:
        run_dash(node, args.port, args.host, args.token or os.environ.get("FUSEWATCH_DASH_TOKEN"), args.fleet)
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("dash", help="serve the live web dashboard")
    add_bus_args(p)
    p.add_argument("--port", type=int, default=8080)
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (127.0.0.1: this machine only; any other "
                                                       "needs the token)")
    p.add_argument("--token", help="the token requests must carry off loopback (default: $FUSEWATCH_DASH_TOKEN, "
                                   "else a new one, printed in the address)")
    p.add_argument("--fleet", nargs="?", const="fleet", metavar="NAME",
                   help="open on the fleet's view (/fleet: the map of every robot and fleet person from "
                        "`fusewatch fleet`, its zones, a time slider over its history)")
    p.set_defaults(func=cmd_dash)
