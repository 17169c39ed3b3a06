"""The fleet's history in SQLite: every sighting (a robot saw a fleet person there then) and every
zone event, written in batches, kept ``keep_days``, read back by time, robot and place.

SQLite in WAL mode needs no server and lets the queries read while the batches are written. A
batch the database cannot take (full, locked, gone) stays in memory, up to a bound, and is tried
again with the next; the overflow is counted, never silent.
"""

from __future__ import annotations

import sqlite3
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

from schemas import FleetRecord
from service.timeparams import when_ns

SCHEMA = """
CREATE TABLE IF NOT EXISTS sightings (stamp_ns INTEGER NOT NULL, robot TEXT NOT NULL, id INTEGER NOT NULL,
    fleet_id INTEGER NOT NULL, x REAL NOT NULL, y REAL NOT NULL, vx REAL, vy REAL, temperature_c REAL);
CREATE INDEX IF NOT EXISTS sightings_time ON sightings (stamp_ns);
CREATE INDEX IF NOT EXISTS sightings_robot_time ON sightings (robot, stamp_ns);
CREATE TABLE IF NOT EXISTS events (stamp_ns INTEGER NOT NULL, zone TEXT NOT NULL, person INTEGER NOT NULL,
    kind TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS events_time ON events (stamp_ns);
"""
Row = tuple[int, str, int, int, float, float, float | None, float | None, float | None]
EventRow = tuple[int, str, int, str]
DEFAULT_LIMIT = 10_000
MAX_LIMIT = 200_000


@dataclass(frozen=True)
class HistoryQuery:
    since_ns: int
    until_ns: int
    robot: str | None = None
    near: tuple[float, float, float] | None = None  # x, y, radius (m)
    limit: int = DEFAULT_LIMIT


def parse_query(params: str, now_ns: int | None = None) -> HistoryQuery:
    """``since=…;until=…;robot=…;near=x,y,r;limit=…`` (Zenoh's selector parameters; the times as
    service.timeparams reads them; since defaults to an hour ago); a bad one is a ValueError
    saying which and why."""
    now_ns = time.time_ns() if now_ns is None else now_ns
    given: dict[str, str] = {}
    for part in filter(None, params.split(";")):
        name, _, value = part.partition("=")
        if name not in ("since", "until", "robot", "near", "limit"):
            raise ValueError(f"unknown parameter {name!r} (since, until, robot, near, limit)")
        given[name] = value
    try:
        since = when_ns(given["since"], now_ns) if "since" in given else now_ns - int(3600e9)
        until = when_ns(given["until"], now_ns) if "until" in given else now_ns
    except ValueError as exc:
        raise ValueError(f"since / until: {exc}") from None
    if until < since:
        raise ValueError(f"until ({given.get('until')}) is before since ({given.get('since')})")
    near = None
    if "near" in given:
        try:
            x, y, r = (float(v) for v in given["near"].split(","))
        except ValueError:
            raise ValueError(f"near={given['near']!r}: give x,y,radius in metres (map frame)") from None
        if not r > 0:
            raise ValueError(f"near={given['near']!r}: the radius must be positive")
        near = (x, y, r)
    limit = DEFAULT_LIMIT
    if "limit" in given:
        if not given["limit"].isdigit() or not 0 < int(given["limit"]) <= MAX_LIMIT:
            raise ValueError(f"limit={given['limit']!r}: give a whole number from 1 to {MAX_LIMIT}")
        limit = int(given["limit"])
    return HistoryQuery(since, until, given.get("robot") or None, near, limit)


class History:
    def __init__(self, path: str | Path, memory_rows: int = 200_000) -> None:
        self.path = str(path)
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path, check_same_thread=False, timeout=0.5, isolation_level=None)
        self._lock = threading.Lock()  # the step writes, queries come on Zenoh's threads
        with self._lock:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")  # WAL: a power cut loses the last batch at most
            self._db.executescript(SCHEMA)
        self.pending: deque[Row] = deque()
        self.pending_events: deque[EventRow] = deque()
        self.memory_rows = memory_rows
        self.dropped = 0  # sightings lost: the database could not take them and memory was full
        self.written = 0

    def add(self, rows: list[Row], events: list[EventRow] | None = None) -> None:
        self.pending.extend(rows)
        self.pending_events.extend(events or [])
        over = len(self.pending) - self.memory_rows
        for _ in range(max(0, over)):
            self.pending.popleft()
        self.dropped += max(0, over)

    def flush(self) -> str | None:
        """Write what waits, in one transaction; the error, if the database would not take it."""
        if not self.pending and not self.pending_events:
            return None
        rows, events = list(self.pending), list(self.pending_events)
        try:
            with self._lock:
                self._db.execute("BEGIN")
                try:
                    self._db.executemany("INSERT INTO sightings VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", rows)
                    self._db.executemany("INSERT INTO events VALUES (?, ?, ?, ?)", events)
                    self._db.execute("COMMIT")
                except BaseException:
                    if self._db.in_transaction:  # SQLite ends some itself (a full disk)
                        self._db.execute("ROLLBACK")
                    raise
        except sqlite3.Error as exc:
            return f"{self.path}: {exc}"
        for _ in rows:
            self.pending.popleft()
        for _ in events:
            self.pending_events.popleft()
        self.written += len(rows)
        return None

    def purge(self, before_ns: int) -> str | None:
        try:
            with self._lock:
                self._db.execute("DELETE FROM sightings WHERE stamp_ns < ?", (before_ns,))
                self._db.execute("DELETE FROM events WHERE stamp_ns < ?", (before_ns,))
        except sqlite3.Error as exc:
            return f"{self.path}: {exc}"
        return None

    def sightings(self, q: HistoryQuery) -> tuple[list[FleetRecord], bool]:
        """The stored sightings ``q`` asks for, oldest first, and whether more matched."""
        sql = "SELECT stamp_ns, robot, id, fleet_id, x, y, vx, vy, temperature_c FROM sightings WHERE stamp_ns >= ? " \
              "AND stamp_ns <= ?"
        args: list[object] = [q.since_ns, q.until_ns]
        if q.robot is not None:
            sql += " AND robot = ?"
            args.append(q.robot)
        if q.near is not None:
            x, y, r = q.near
            sql += " AND x BETWEEN ? AND ? AND y BETWEEN ? AND ? AND (x - ?) * (x - ?) + (y - ?) * (y - ?) <= ?"
            args += [x - r, x + r, y - r, y + r, x, x, y, y, r * r]
        sql += " ORDER BY stamp_ns LIMIT ?"
        args.append(q.limit + 1)
        with self._lock:
            rows = self._db.execute(sql, args).fetchall()
        out = [FleetRecord(stamp_ns=t, robot=rb, id=i, fleet_id=f, position_m=(x_, y_),
                           velocity_mps=(vx, vy) if vx is not None and vy is not None else None, temperature_c=tc)
               for t, rb, i, f, x_, y_, vx, vy, tc in rows[: q.limit]]
        return out, len(rows) > q.limit

    def events(self, since_ns: int, until_ns: int) -> list[EventRow]:
        with self._lock:
            return list(self._db.execute("SELECT stamp_ns, zone, person, kind FROM events WHERE stamp_ns BETWEEN ? AND ? "
                                         "ORDER BY stamp_ns", (since_ns, until_ns)))

    def close(self) -> None:
        self.flush()
        with self._lock:
            self._db.close()
