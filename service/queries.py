"""Queryables the supervisor serves for the whole robot: ``q/config`` and ``q/health``."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import zenoh

from schemas import ConfigSnapshot, Header, Health, encode
from service import keys
from service.bus import Bus


def serve_config_and_health(bus: Bus, config: ConfigSnapshot,
                            health: Callable[[], dict[str, tuple[Header, Health]]]) -> list[Any]:
    cfg_key = bus.key(keys.Q_CONFIG)
    health_key = bus.key(keys.Q_HEALTH)

    def on_config(query: zenoh.Query) -> None:
        query.reply(cfg_key, encode(config, Header(robot=bus.robot, source="supervisor", stamp_ns=time.time_ns())))

    def on_health(query: zenoh.Query) -> None:
        # One reply per process: the latest Health each one published.
        for header, body in health().values():
            query.reply(health_key, encode(body, header))

    return [bus.session.declare_queryable(cfg_key, on_config), bus.session.declare_queryable(health_key, on_health)]
