"""``fusewatch certs``: a fleet's CA, and a certificate per robot or viewer (service/fleet/certs.py).

    fusewatch certs init --dir /etc/fusewatch/fleet           # once per fleet, on a trusted machine
    fusewatch certs issue alpha --dir /etc/fusewatch/fleet    # alpha.crt + alpha.key, for robot alpha
    fusewatch certs issue router --host fleet-router.local    # the router's, for the names it is reached at
"""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_DIR = "/etc/fusewatch/fleet"


def cmd_certs(args: argparse.Namespace) -> int:
    from service.fleet.certs import init_ca, issue

    folder = Path(args.dir)
    if args.certs_command == "init":
        print(f"fleet CA: {init_ca(folder)} (keep {folder / 'ca.key'} off the robots)")
    else:
        crt, key = issue(folder, args.name, args.host or [])
        print(f"{args.name}: {crt} and {key}, with {folder / 'ca.crt'}, go on that robot or viewer")
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("certs", help="a fleet's CA and its robots' and viewers' certificates")
    csub = p.add_subparsers(dest="certs_command", required=True)
    i = csub.add_parser("init", help="make the fleet CA")
    i.add_argument("--dir", default=DEFAULT_DIR)
    i.set_defaults(func=cmd_certs)
    s = csub.add_parser("issue", help="a certificate and key for a robot, a viewer or the router")
    s.add_argument("name", help="its common name: the robot's name, or the viewer's")
    s.add_argument("--dir", default=DEFAULT_DIR)
    s.add_argument("--host", action="append", help="a name or address it is reached at (repeatable)")
    s.set_defaults(func=cmd_certs)
