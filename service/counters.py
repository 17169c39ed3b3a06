"""What a process counts about its traffic, per key: the bus counts what it receives and
publishes, the runner what a step could not use; the health report reads them (runtime/health.py)."""

from __future__ import annotations

import threading
from collections import defaultdict
from dataclasses import dataclass, field


@dataclass
class Counters:
    """Per-key counts of a process's traffic; written by its threads, read by the health report."""

    received: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    published: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    drops: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    decode_errors: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    last_error: str | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)

    def bad(self, key: str, why: str) -> None:
        """A message on ``key`` that could not be used: counted, and remembered as the last error."""
        with self.lock:
            self.decode_errors[key] += 1
            self.last_error = f"{key}: {why}"

    def sent(self, key: str) -> None:
        with self.lock:
            self.published[key] += 1
