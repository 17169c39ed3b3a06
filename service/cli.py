"""The ``fusewatch`` command line. Each subcommand is a small function over parsed arguments."""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

from service.arguments import add_bus_args, config_from_args, overrides, tool_process
from service.config import load_config
from service.errors import EXIT_CANNOT_START, ConfigError, FusewatchError
from service.preflight import absent_devices, check_files

logger = logging.getLogger("fusewatch")


def cmd_run(args: argparse.Namespace) -> int:
    from service.supervisor import Supervisor

    ov = overrides(args)
    cfg = ov.load()
    check_files(cfg)
    for line in absent_devices(cfg):
        print(f"warning: {line}", file=sys.stderr, flush=True)
    return Supervisor(cfg, ov, args.connect).run()


def cmd_node(args: argparse.Namespace) -> int:
    from service.runtime.runner import run_process

    return run_process(args.name, config_from_args(args), args.connect)


def cmd_status(args: argparse.Namespace) -> int:
    from service.status import collect, render_json, render_table

    robot = "*" if args.all else (args.robot or config_from_args(args).robot)
    with tool_process(args, "status") as node:
        latest = collect(node.bus, robot, args.wait)
    latest.pop(f"{node.cfg.robot}/status", None)
    if not latest:
        print(f"no health from robot {robot!r} within {args.wait:.1f} s (is `fusewatch run` up?)", file=sys.stderr)
        return 1
    print(render_json(latest) if args.json else render_table(latest))
    return 0


def cmd_config_check(args: argparse.Namespace) -> int:
    from service.graph import build_graph

    rc = 0
    for path in args.files:
        try:
            cfg = load_config(path)
            check_files(cfg)
            for line in absent_devices(cfg):
                print(f"warning: {line}")
            unread = [f"{key} ({n.section})" for n, key in build_graph(cfg).unread()]
            if unread:
                print(f"info: {path}: no process of the robot reads {', '.join(unread)}: for subscribers only")
            print(f"{path}: ok")
        except ConfigError as exc:
            for line in exc.problems:
                print(line)
            rc = 1
    return rc


def cmd_config_show(args: argparse.Namespace) -> int:
    print(json.dumps(json.loads(config_from_args(args).model_dump_json()), indent=2))
    return 0


def cmd_graph(args: argparse.Namespace) -> int:
    from service.graph import build_fleet_graph, build_graph, readme_configs, readme_graphs, render, with_graphs

    if args.readme:  # the default run's graph and each rig's, into the README between its markers
        readme = Path(args.readme)
        readme.write_text(with_graphs(readme.read_text(encoding="utf-8"), readme_graphs(readme_configs())),
                          encoding="utf-8")
        return 0
    cfg = load_config(args.config)
    print(render(build_fleet_graph(cfg) if args.fleet else build_graph(cfg), args.format))
    return 0


def cmd_schemas_export(args: argparse.Namespace) -> int:
    from schemas.export import export

    for path in export(Path(args.dir)):
        print(path)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from bench.harness import MEASURED, discover, one_core, run_stage

    stages = discover()
    known = sorted(stages) + sorted(MEASURED)
    names = args.stages or sorted(stages)  # the live pipeline runs only when asked for by name
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"unknown stage(s) {', '.join(unknown)}; known: {', '.join(known)}", file=sys.stderr)
        return 2
    if args.model:  # for the stages that run the whole service (the pipeline)
        os.environ["FUSEWATCH_BENCH_MODEL"] = str(Path(args.model).resolve())
    for name in names:
        if name in MEASURED:
            result = {"stage": name, **MEASURED[name]()}
        else:
            one_core()
            result = run_stage(stages[name], args.iterations)
        if args.json:
            print(json.dumps(result), flush=True)
        else:
            extra = {k: v for k, v in result.items() if k not in ("stage", "p50_ms", "p99_ms", "per_s")}
            if "p50_ms" in result and result["p50_ms"] is not None:
                print(f"{name:12s} p50 {result['p50_ms']:8.3f} ms  p99 {result['p99_ms']:8.3f} ms  "
                      f"{result['per_s']:9.1f}/s  {extra}", flush=True)
            else:
                print(f"{name:12s} {extra}", flush=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fusewatch", description="find people with fused sensors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_service_commands(sub)
    _add_configuration_commands(sub)

    p = sub.add_parser("bench", help="benchmarks, one JSON line per stage")
    p.add_argument("stages", nargs="*")
    p.add_argument("--json", action="store_true")
    p.add_argument("--iterations", type=int)
    p.add_argument("--model", help="pipeline: run the service with this ONNX detector (as `fusewatch run --model`)")
    p.set_defaults(func=cmd_bench)

    from service import tools

    tools.add_commands(sub)
    return parser


def _add_service_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """run, node, status: the service and what it says of itself."""
    p = sub.add_parser("run", help="run the whole service (the supervisor)")
    add_bus_args(p)
    p.add_argument("--listen", "-l", metavar="ENDPOINT", action="append", help="where the supervisor listens")
    p.add_argument("--model", metavar="M.onnx", help="ONNX person detector for the detection worker")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("node", help="run one configured process (what the supervisor starts)")
    p.add_argument("name")
    add_bus_args(p)
    p.add_argument("--listen", "-l", action="append")
    p.add_argument("--model")
    p.set_defaults(func=cmd_node)

    p = sub.add_parser("status", help="health of every process")
    add_bus_args(p)
    p.add_argument("--all", action="store_true", help="every robot reachable")
    p.add_argument("--json", action="store_true")
    p.add_argument("--wait", type=float, default=2.5, help="seconds to listen for health")
    p.set_defaults(func=cmd_status)


def _add_configuration_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """config check / show, graph, schemas export: what a configuration and the messages are."""
    from service.graph import FORMATS

    p = sub.add_parser("config", help="check or show a configuration")
    csub = p.add_subparsers(dest="config_command", required=True)
    c = csub.add_parser("check", help="validate files; one line per problem, exit 1 on any")
    c.add_argument("files", nargs="+")
    c.set_defaults(func=cmd_config_check)
    c = csub.add_parser("show", help="print the resolved configuration as JSON")
    add_bus_args(c)
    c.set_defaults(func=cmd_config_show)

    p = sub.add_parser("graph", help="the processes and the keys between them, from the configuration")
    p.add_argument("--config", "-c", metavar="FILE", help="configuration TOML (default: the simulated scene)")
    p.add_argument("--format", "-f", choices=FORMATS, default="text")
    p.add_argument("--readme", metavar="README.md", help="write the default run's and each rig's graph into it")
    p.add_argument("--fleet", action="store_true", help="the fleet's server (`fusewatch fleet`, its [fleet] section): "
                                                        "what it reads of every robot and publishes")
    p.set_defaults(func=cmd_graph)

    p = sub.add_parser("schemas", help="message schemas")
    ssub = p.add_subparsers(dest="schemas_command", required=True)
    s = ssub.add_parser("export", help="write the JSON Schema of every message")
    s.add_argument("dir")
    s.set_defaults(func=cmd_schemas_export)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command not in ("run", "node"):
        logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        for line in exc.problems:
            print(line, file=sys.stderr)
        return EXIT_CANNOT_START
    except FusewatchError as exc:
        print(f"fusewatch {args.command}: {exc}", file=sys.stderr)
        return EXIT_CANNOT_START
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
