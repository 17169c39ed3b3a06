"""Pacing a simulated sensor: ticks at its rate, capture stamps with its own clock jitter."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np

from service.node import Node


def ticks(node: Node, rate_hz: float, jitter_ms: float, epoch_ns: int, seed: int) -> Iterator[tuple[int, int, float]]:
    """Yield (frame number, capture stamp ns, scene time s) at ``rate_hz`` until the node stops.

    A tick that is late by more than a period is skipped and counted, as a real sensor drops a
    frame its host did not read in time.
    """
    period_ns = int(1e9 / rate_hz)
    rng = np.random.default_rng(seed)
    k = 0
    next_ns = time.time_ns()
    while not node.stop.is_set():
        delay = (next_ns - time.time_ns()) / 1e9
        if delay > 0 and node.stop.wait(delay):
            return
        jitter = int(np.clip(rng.normal(0.0, jitter_ms), -3 * jitter_ms, 3 * jitter_ms) * 1e6) if jitter_ms > 0 else 0
        stamp = min(next_ns + jitter, time.time_ns())  # a capture is never stamped in the future
        yield k, stamp, (stamp - epoch_ns) / 1e9
        k += 1
        next_ns += period_ns
        behind = time.time_ns() - next_ns
        if behind > period_ns:
            skipped = behind // period_ns
            node.bus.counters.drops["capture"] += int(skipped)
            next_ns += skipped * period_ns
            k += int(skipped)
