"""``fusewatch metrics``: a Prometheus endpoint for every robot reachable on the bus."""

from __future__ import annotations

import argparse

import zenoh

from service.arguments import add_bus_args, tool_process


def cmd_metrics(args: argparse.Namespace) -> int:
    from schemas import Health, SchemaError, decode
    from service import keys
    from service.prometheus import HealthBook, serve

    book = HealthBook()

    def on_health(sample: zenoh.Sample) -> None:
        try:
            book.add(keys.robot_of(str(sample.key_expr)), decode(sample.payload.to_bytes(), Health).body)
        except SchemaError:
            pass

    with tool_process(args, "metrics") as node:
        node.bus.session.declare_subscriber("fusewatch/*/health/*", on_health)
        serve(book, args.port, args.host)
        print(f"fusewatch metrics: http://{args.host}:{args.port}/metrics", flush=True)
        node.stop.wait()
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("metrics", help="Prometheus metrics endpoint (rates, drops, latencies)")
    add_bus_args(p)
    p.add_argument("--port", type=int, default=9108)
    p.add_argument("--host", default="127.0.0.1")
    p.set_defaults(func=cmd_metrics)
