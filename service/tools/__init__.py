"""Command-line tools beyond the service itself: record, replay, query, calibrate, detect, dash."""

from __future__ import annotations

import argparse
import importlib

# Each tool module defines add_command(subparsers).
TOOL_MODULES = ["service.tools.record", "service.tools.replay", "service.tools.query", "service.tools.calibrate",
                "service.tools.detect", "service.tools.dash", "service.tools.router", "service.tools.demo",
                "service.tools.metrics", "service.tools.foxglove", "service.tools.doctor",
                "service.tools.certs", "service.tools.devices", "service.tools.export", "service.tools.eval_terrain",
                "service.tools.unwrap", "service.tools.model",
                "service.tools.eval_tracking", "service.tools.eval_laser",
                "service.tools.eval_radar", "service.tools.eval_gtrack", "service.tools.fleet"]


def add_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    for name in TOOL_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue
        module.add_command(sub)
