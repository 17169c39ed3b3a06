"""A bounded in-memory history of published People, for q/people/history."""

from __future__ import annotations

import threading
import time
from collections import deque

from schemas import Header, decode, encode
from service.runtime import Emit
from service.timeparams import when_ns


def parse_window(parameters: str, now_ns: int | None = None) -> tuple[int, int, int]:
    """``since=..;until=..;limit=..`` -> (since_ns, until_ns, limit).

    since/until as ``service.timeparams.when_ns`` reads them (``since=-10s``: the last ten seconds).
    """
    now = now_ns if now_ns is not None else time.time_ns()
    args = dict(p.split("=", 1) for p in parameters.replace("&", ";").split(";") if "=" in p)

    def when(v: str | None, default: int) -> int:
        return default if v is None or v == "" else when_ns(v, now)

    since = when(args.get("since"), 0)
    until = when(args.get("until"), now)
    limit = int(args.get("limit", "200"))
    if limit <= 0:
        raise ValueError(f"limit must be positive, got {limit}")
    return since, until, min(limit, 2000)


MAX_ITEMS = 4000  # 2 minutes at 30 Hz; under overload the count, not the time, bounds the memory


class PeopleHistory:
    """The People messages published in the last ``keep_s`` seconds of capture time (at most
    ``max_items`` of them), kept encoded: a message of a few people is ~1 KB packed and ten
    times that as Python objects, which over 4000 messages is the difference that matters.

    Written by the step, read by queries in Zenoh's threads: hence the lock.
    """

    def __init__(self, keep_s: float, max_items: int = MAX_ITEMS) -> None:
        self.keep_ns = int(keep_s * 1e9)
        self._items: deque[tuple[int, str, bytes]] = deque(maxlen=max_items)  # stamp, key, packed
        self._latest: Emit | None = None
        self._lock = threading.Lock()

    def add(self, item: Emit) -> None:
        packed = encode(item.body, Header(stamp_ns=item.stamp_ns, frame_id=item.frame_id, stages=dict(item.stages or {})))
        with self._lock:
            self._latest = item
            self._items.append((item.stamp_ns, item.key, packed))
            while self._items and self._items[0][0] < item.stamp_ns - self.keep_ns:
                self._items.popleft()

    def latest(self) -> Emit | None:
        with self._lock:
            return self._latest

    def window(self, since_ns: int, until_ns: int, limit: int) -> list[Emit]:
        with self._lock:
            items = [it for it in self._items if since_ns <= it[0] <= until_ns][-limit:]
        out = []
        for _, key, packed in items:
            env = decode(packed)
            out.append(Emit(key, env.body, env.header.stamp_ns, env.header.frame_id, env.header.stages))
        return out
