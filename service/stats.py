"""Stage latency windows: the last N samples of each stage, summarised as p50 / p99."""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

from schemas import StageLatency


class LatencyWindow:
    def __init__(self, size: int = 1000) -> None:
        self._values: dict[str, deque[float]] = {}
        self._size = size
        self._lock = threading.Lock()

    def add(self, stage: str, ms: float) -> None:
        with self._lock:
            self._values.setdefault(stage, deque(maxlen=self._size)).append(ms)

    def summary(self) -> dict[str, StageLatency]:
        with self._lock:
            snap = {k: np.fromiter(v, float) for k, v in self._values.items() if v}
        return {
            k: StageLatency(p50_ms=float(np.percentile(v, 50)), p99_ms=float(np.percentile(v, 99)), count=len(v))
            for k, v in snap.items()
        }
