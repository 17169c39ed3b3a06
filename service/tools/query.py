"""``fusewatch query KEYEXPR``: ask every robot that answers, e.g. ``fusewatch/*/q/people``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from schemas import Envelope, People
from schemas.codec import to_jsonable
from service import keys
from service.arguments import add_bus_args, tool_process


def render_people(env: Envelope[Any]) -> list[str]:
    people: People = env.body
    if not people.people:
        return ["  (nobody in view)"]
    rows = ["  ID   DIST m  TEMP °C  SPEED m/s  HEADING °  SOURCES"]
    for p in people.people:
        def f(v: float | None, fmt: str) -> str:
            return format(v, fmt) if v is not None else "-"
        import math

        heading = math.degrees(p.heading_rad) if p.heading_rad is not None else None
        rows.append(f"  {p.id:<4} {f(p.distance_m, '6.2f'):>6}  {f(p.temperature_c, '7.1f'):>7}  {f(p.speed_mps, '9.2f'):>9}"
                    f"  {f(heading, '9.0f'):>9}  {','.join(p.sources)}"
                    + (f"  degraded: {','.join(p.degraded)}" if p.degraded else ""))
    return rows


def cmd_query(args: argparse.Namespace) -> int:

    selector = args.keyexpr
    with tool_process(args, "query") as node:
        time.sleep(0.3)  # let the session learn its peers' routes
        expected: set[str] = set()
        try:
            robots = f"{keys.ROOT}/*/{keys.alive('supervisor')}"
            for reply in node.bus.session.liveliness().get(robots, timeout=min(args.timeout, 2.0)):
                if reply.ok is not None:
                    expected.add(keys.robot_of(str(reply.ok.key_expr)))
        except Exception:  # liveliness is a courtesy: the replies are what count
            pass
        t0 = time.monotonic()
        replies = node.bus.get(selector, timeout=args.timeout)
        took = time.monotonic() - t0
    answered: set[str] = set()
    for key, env in replies:
        robot = keys.robot_of(key)
        answered.add(robot)
        if isinstance(env, str):
            print(json.dumps({"key": key, "robot": robot, "error": env}) if args.json
                  else f"== {robot or '?'}  {key}: error: {env}")
            continue
        if args.json:
            print(json.dumps({"key": key, "robot": robot, "schema": env.schema, "header": env.header.model_dump(),
                              "body": to_jsonable(env.body.model_dump())}))
        else:
            print(f"== {robot}  {key}  {env.schema}  seq {env.header.seq}  stamp {env.header.stamp_ns}")
            if isinstance(env.body, People):
                print("\n".join(render_people(env)))
            else:
                print(json.dumps(to_jsonable(env.body.model_dump()), indent=2, default=str))
    if "" in answered:  # an error reply does not say which robot sent it
        expected.clear()
    for robot in sorted(expected - answered):
        line = f"no answer from robot {robot!r} within {args.timeout:.1f} s"
        print(json.dumps({"robot": robot, "error": line}) if args.json else f"== {robot}: {line}")
    if not replies:
        print(f"no replies to {selector} within {args.timeout:.1f} s ({took:.1f} s)", file=sys.stderr)
        return 1
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("query", help="query robots, e.g. 'fusewatch/*/q/people'")
    add_bus_args(p)
    p.add_argument("keyexpr", help="key expression; add ?since=-10s for q/people/history")
    p.add_argument("--json", action="store_true", help="one JSON line per reply")
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for replies")
    p.set_defaults(func=cmd_query)
