"""Prometheus metrics from health messages: rates, drops, decode errors, stage latencies.

Served by ``fusewatch metrics`` for every robot reachable on the bus (it listens to every
process's ``health/*``, so it can run anywhere the bus reaches).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

from prometheus_client import start_http_server
from prometheus_client.core import REGISTRY, CounterMetricFamily, GaugeMetricFamily
from prometheus_client.registry import Collector

from schemas import Health


class HealthCollector(Collector):
    """Turns the latest Health of each (robot, process) into metric families at scrape time."""

    def __init__(self, latest: Callable[[], dict[tuple[str, str], tuple[float, Health]]]) -> None:
        self.latest = latest

    def collect(self) -> Iterator[GaugeMetricFamily | CounterMetricFamily]:
        labels = ["robot", "process"]
        per_key, per_stage = labels + ["key"], labels + ["stage", "quantile"]
        up = GaugeMetricFamily("fusewatch_up", "1 if the process reported alive in the last 3 s", labels=labels)
        rin = GaugeMetricFamily("fusewatch_rate_in_hz", "messages received per second", labels=per_key)
        rout = GaugeMetricFamily("fusewatch_rate_out_hz", "messages published per second", labels=per_key)
        drops = CounterMetricFamily("fusewatch_drops", "messages dropped (ring overwrites, missed captures)", labels=per_key)
        bad = CounterMetricFamily("fusewatch_decode_errors", "messages that failed to decode or validate", labels=per_key)
        lat = GaugeMetricFamily("fusewatch_stage_latency_ms", "stage latency over the last 1000 items", labels=per_stage)
        now = time.monotonic()
        for (robot, proc), (seen, h) in sorted(self.latest().items()):
            base = [robot, proc]
            up.add_metric(base, 1.0 if (h.alive and now - seen < 3.0) else 0.0)
            for k, v in h.rates_in_hz.items():
                rin.add_metric(base + [k], v)
            for k, v in h.rates_out_hz.items():
                rout.add_metric(base + [k], v)
            for k, v in h.drops.items():
                drops.add_metric(base + [k], v)
            for k, v in h.decode_errors.items():
                bad.add_metric(base + [k], v)
            for stage, s in h.latency_ms.items():
                lat.add_metric(base + [stage, "0.5"], s.p50_ms)
                lat.add_metric(base + [stage, "0.99"], s.p99_ms)
        yield from (up, rin, rout, drops, bad, lat)


class HealthBook:
    """Latest Health per (robot, process), fed from a Zenoh callback."""

    def __init__(self) -> None:
        self._items: dict[tuple[str, str], tuple[float, Health]] = {}
        self._lock = threading.Lock()

    def add(self, robot: str, h: Health) -> None:
        with self._lock:
            self._items[(robot, h.process)] = (time.monotonic(), h)

    def snapshot(self) -> dict[tuple[str, str], tuple[float, Health]]:
        with self._lock:
            return dict(self._items)


def serve(book: HealthBook, port: int, host: str = "127.0.0.1") -> None:
    REGISTRY.register(HealthCollector(book.snapshot))
    start_http_server(port, addr=host)
