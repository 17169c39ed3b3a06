"""Queryables the supervisor serves for the whole robot: ``q/config`` and ``q/health``."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from schemas import ConfigSnapshot, Header, Health
from service import keys
from service.bus import Bus


def serve_config_and_health(bus: Bus, config: ConfigSnapshot,
                            health: Callable[[], dict[str, tuple[Header, Health]]]) -> list[Any]:
    def on_config(_params: str) -> tuple[ConfigSnapshot, Header]:
        return config, Header(robot=bus.robot, source="supervisor", stamp_ns=time.time_ns())

    def on_health(_params: str) -> list[tuple[Health, Header]]:
        # one reply per process: the latest Health each one published
        return [(body, header) for header, body in health().values()]

    return [bus.queryable(keys.Q_CONFIG, on_config), bus.queryable(keys.Q_HEALTH, on_health)]
