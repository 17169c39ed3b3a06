"""What a process counts about its traffic, and the Health message made from it at 1 Hz."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping
from typing import Literal

from schemas import Health
from service import keys
from service.counters import Counters
from service.stats import LatencyWindow


class HealthReport:
    """Builds a process's Health: counts and their rates since the last report, stage latencies,
    and the conditions the process is degraded by."""

    def __init__(self, name: str, counters: Counters, clock: Callable[[], float] = time.monotonic) -> None:
        self.name, self.counters, self.clock = name, counters, clock
        self.latency = LatencyWindow()
        self.started = clock()
        self._last: tuple[float, dict[str, int], dict[str, int]] | None = None

    def observe(self, timings: Mapping[str, float]) -> None:
        for stage, seconds in timings.items():
            self.latency.add(stage, seconds * 1000.0)

    def health(self, alive: bool = True, degraded: Iterable[str] = (), info: Mapping[str, float | int | str] | None = None,
               errors: Mapping[str, int] | None = None, drops: Mapping[str, int] | None = None) -> Health:
        c = self.counters
        now = self.clock()
        with c.lock:
            received, published = dict(c.received), dict(c.published)
            dropped, bad, last = dict(c.drops), dict(c.decode_errors), c.last_error
        dropped.update(drops or {})
        bad.update(errors or {})
        rin: dict[str, float] = {}
        rout: dict[str, float] = {}
        if self._last is not None:
            t0, r0, p0 = self._last
            dt = max(now - t0, 1e-3)
            rin = {k: (v - r0.get(k, 0)) / dt for k, v in received.items()}
            rout = {k: (v - p0.get(k, 0)) / dt for k, v in published.items()}
        self._last = (now, received, published)
        own = keys.health(self.name)
        published.pop(own, None)
        rout.pop(own, None)
        flags = sorted(set(degraded))
        status: Literal["ok", "degraded", "stopping"] = "stopping" if not alive else ("degraded" if flags else "ok")
        return Health(process=self.name, pid=os.getpid(), alive=alive, uptime_s=now - self.started, status=status,
                      degraded=flags, rates_in_hz=rin, rates_out_hz=rout, received=received, published=published,
                      drops=dropped, decode_errors=bad, latency_ms=self.latency.summary(), info=dict(info or {}),
                      last_error=last)

