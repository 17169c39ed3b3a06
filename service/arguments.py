"""What every command that talks to the bus shares: ``--config``, ``--robot``, ``--connect``,
and the configuration they resolve to. The one place command-line overrides are applied."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from service.config import FusewatchConfig, load_config
from service.runtime.process import Process


def add_bus_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", "-c", metavar="FILE", help="configuration TOML (default: the simulated scene)")
    parser.add_argument("--connect", "-e", metavar="ENDPOINT", action="append",
                        help="zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    parser.add_argument("--robot", metavar="NAME", help="robot name (overrides the configuration)")


def add_source_args(parser: argparse.ArgumentParser, sim: str, recording: str) -> None:
    """--sim or --recording FILE.mcap: where a calibration or an export takes its views from."""
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--sim", action="store_true", help=sim)
    src.add_argument("--recording", metavar="FILE.mcap", help=recording)


@dataclass(frozen=True)
class Overrides:
    """A configuration file and what the command line changes in it (picklable: the supervisor
    hands it to each child, which loads the same configuration)."""

    config: str | None = None
    robot: str | None = None
    listen: tuple[str, ...] = ()
    model: str | None = None

    def load(self) -> FusewatchConfig:
        cfg = load_config(self.config, {"robot": self.robot})
        if self.listen:
            cfg.zenoh.listen = list(self.listen)
        if self.model:
            cfg.workers.detect.model = self.model
            cfg.workers.detect.detector = "onnx"
        return cfg


def overrides(args: argparse.Namespace) -> Overrides:
    return Overrides(config=getattr(args, "config", None), robot=getattr(args, "robot", None),
                     listen=tuple(getattr(args, "listen", None) or ()), model=getattr(args, "model", None))


def config_from_args(args: argparse.Namespace) -> FusewatchConfig:
    return overrides(args).load()


def tool_process(args: argparse.Namespace, name: str) -> Process:
    """A process for a command-line tool: connects to --connect, or to the configured supervisor."""
    return Process(name, config_from_args(args), getattr(args, "connect", None))
