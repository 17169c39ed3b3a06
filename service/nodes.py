"""Which code runs as process NAME: a driver for each sensor kind, or a worker."""

from __future__ import annotations

import importlib
import logging

from service.config import FusewatchConfig
from service.errors import ConfigError
from service.node import Node

logger = logging.getLogger(__name__)

# module that holds ``run(node, spec)`` for each driver kind, and ``run(node)`` for each worker
DRIVERS = {
    "sim_rgbd": "drivers.sim.rgbd",
    "sim_thermal": "drivers.sim.thermal",
    "sim_radar": "drivers.sim.radar",
    "sim_tof": "drivers.sim.tof",
    "sim_laser": "drivers.sim.laser",
    "ti_mmwave": "drivers.radar.ti_driver",
    "radar_cube_file": "drivers.radar.cube_file",
}
WORKERS = {
    "fusion": "service.fusion.worker",
    "radar": "service.radar.worker",
    "detect": "service.detect.worker",
}


def run_node(name: str, cfg: FusewatchConfig, connect: list[str] | None) -> int:
    spec = cfg.sensor(name)
    if spec is not None:
        module = importlib.import_module(DRIVERS[spec.kind])
        with Node(name, cfg, connect) as node:
            module.run(node, spec)
        return 0
    if name in WORKERS:
        module = importlib.import_module(WORKERS[name])
        with Node(name, cfg, connect) as node:
            module.run(node)
        return 0
    known = [s.name for s in cfg.sensors if s.enabled] + list(WORKERS)
    raise ConfigError([f"no process named {name!r}; configured: {', '.join(known)}"])
