"""A bounded in-memory history of published People, for q/people/history."""

from __future__ import annotations

import threading
import time
from collections import deque

from service.runtime import Emit


def parse_window(parameters: str, now_ns: int | None = None) -> tuple[int, int, int]:
    """``since=..;until=..;limit=..`` -> (since_ns, until_ns, limit).

    since/until are ns since the epoch, or seconds relative to now when negative or suffixed
    with ``s`` (``since=-10s``: the last ten seconds).
    """
    now = now_ns if now_ns is not None else time.time_ns()
    args = dict(p.split("=", 1) for p in parameters.replace("&", ";").split(";") if "=" in p)

    def when(v: str | None, default: int) -> int:
        if v is None or v == "":
            return default
        v = v.strip()
        if v.endswith("s"):
            return now + int(float(v[:-1]) * 1e9)
        x = float(v)
        return now + int(x * 1e9) if x <= 0 else int(x)

    since = when(args.get("since"), 0)
    until = when(args.get("until"), now)
    limit = int(args.get("limit", "200"))
    if limit <= 0:
        raise ValueError(f"limit must be positive, got {limit}")
    return since, until, min(limit, 2000)


class PeopleHistory:
    """The People messages published in the last ``keep_s`` seconds of capture time.

    Written by the step, read by queries in Zenoh's threads: hence the lock.
    """

    def __init__(self, keep_s: float) -> None:
        self.keep_ns = int(keep_s * 1e9)
        self._items: deque[Emit] = deque()
        self._lock = threading.Lock()

    def add(self, item: Emit) -> None:
        with self._lock:
            self._items.append(item)
            while self._items and self._items[0].stamp_ns < item.stamp_ns - self.keep_ns:
                self._items.popleft()

    def latest(self) -> Emit | None:
        with self._lock:
            return self._items[-1] if self._items else None

    def window(self, since_ns: int, until_ns: int, limit: int) -> list[Emit]:
        with self._lock:
            items = [it for it in self._items if since_ns <= it.stamp_ns <= until_ns]
        return items[-limit:]
