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

from schemas import FleetHistory
from service.timeparams import when_ns

SCHEMA = """
CREATE TABLE IF NOT EXISTS sightings (stamp_ns INTEGER NOT NULL, robot TEXT NOT NULL, id INTEGER NOT NULL,
    fleet_id INTEGER NOT NULL, x REAL NOT NULL, y REAL NOT NULL, vx REAL, vy REAL, temperature_c REAL);
CREATE INDEX IF NOT EXISTS sightings_time ON sightings (stamp_ns);
CREATE INDEX IF NOT EXISTS sightings_robot_time ON sightings (robot, stamp_ns);
CREATE TABLE IF NOT EXISTS events (stamp_ns INTEGER NOT NULL, zone TEXT NOT NULL, person INTEGER NOT NULL,
    kind TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS events_time ON events (stamp_ns);
CREATE TABLE IF NOT EXISTS zone_minutes (minute_ns INTEGER NOT NULL, zone TEXT NOT NULL, people INTEGER NOT NULL);
CREATE INDEX IF NOT EXISTS zone_minutes_time ON zone_minutes (minute_ns);
"""
Row = tuple[int, str, int, int, float, float, float | None, float | None, float | None]
EventRow = tuple[int, str, int, str]
MinuteRow = tuple[int, str, int]  # (minute's start ns, zone, people)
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


def open_history(database: str, memory_rows: int = 200_000) -> History:
    """SQLite at a path, or PostgreSQL at a ``postgresql://`` address (service/fleet/postgres.py)."""
    if database.startswith(("postgresql://", "postgres://")):
        from service.fleet.postgres import PostgresHistory

        pg: History = PostgresHistory(database, memory_rows)
        return pg
    if "://" in database:
        raise ValueError(f"{database.split('://')[0]}:// is not a database fusewatch knows: give an SQLite file "
                         "or postgresql://user@host/db")
    return History(database, memory_rows)


class History:
    """SQLite; the batching, the bound and the queries are every database's (PostgresHistory)."""

    ERRORS: tuple[type[Exception], ...] = (sqlite3.Error,)
    MARK = "?"  # the driver's placeholder

    def __init__(self, path: str | Path, memory_rows: int = 200_000) -> None:
        self.path = str(path)
        self._lock = threading.Lock()  # the step writes, queries come on Zenoh's threads
        self.pending: deque[Row] = deque()
        self.pending_events: deque[EventRow] = deque()
        self.pending_minutes: deque[MinuteRow] = deque()
        self.memory_rows = memory_rows
        self.dropped = 0  # sightings lost: the database could not take them and memory was full
        self.written = 0
        self._open()

    def _open(self) -> None:
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path, check_same_thread=False, timeout=0.5, isolation_level=None)
        with self._lock:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")  # WAL: a power cut loses the last batch at most
            self._db.executescript(SCHEMA)

    def add(self, rows: list[Row], events: list[EventRow] | None = None, minutes: list[MinuteRow] | None = None) -> None:
        self.pending.extend(rows)
        self.pending_events.extend(events or [])
        self.pending_minutes.extend(minutes or [])
        over = len(self.pending) - self.memory_rows
        for _ in range(max(0, over)):
            self.pending.popleft()
        self.dropped += max(0, over)

    def flush(self) -> str | None:
        """Write what waits, in one transaction; the error, if the database would not take it."""
        if not self.pending and not self.pending_events and not self.pending_minutes:
            return None
        rows, events, minutes = list(self.pending), list(self.pending_events), list(self.pending_minutes)
        try:
            with self._lock:
                self._write(rows, events, minutes)
        except self.ERRORS as exc:
            return f"{self.where()}: {exc}"
        for _ in rows:
            self.pending.popleft()
        for _ in events:
            self.pending_events.popleft()
        for _ in minutes:
            self.pending_minutes.popleft()
        self.written += len(rows)
        return None

    def where(self) -> str:
        return self.path

    def _write(self, rows: list[Row], events: list[EventRow], minutes: list[MinuteRow]) -> None:
        self._db.execute("BEGIN")
        try:
            self._db.executemany("INSERT INTO sightings VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", rows)
            self._db.executemany("INSERT INTO events VALUES (?, ?, ?, ?)", events)
            self._db.executemany("INSERT INTO zone_minutes VALUES (?, ?, ?)", minutes)
            self._db.execute("COMMIT")
        except BaseException:
            if self._db.in_transaction:  # SQLite ends some itself (a full disk)
                self._db.execute("ROLLBACK")
            raise

    def _select(self, sql: str, args: list[object]) -> list[tuple[object, ...]]:
        return list(self._db.execute(sql, args).fetchall())

    def _delete(self, sql: str, args: list[object]) -> None:
        self._db.execute(sql, args)

    def purge(self, before_ns: int) -> str | None:
        try:
            with self._lock:
                for table, column in (("sightings", "stamp_ns"), ("events", "stamp_ns"), ("zone_minutes", "minute_ns")):
                    self._delete(f"DELETE FROM {table} WHERE {column} < {self.MARK}", [before_ns])
        except self.ERRORS as exc:
            return f"{self.where()}: {exc}"
        return None

    def sightings(self, q: HistoryQuery) -> FleetHistory:
        """The stored sightings ``q`` asks for, oldest first, saying whether more matched (a
        database that cannot answer is a ValueError: the asker's reply says so)."""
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
        try:
            with self._lock:
                rows = self._select(sql.replace("?", self.MARK), args)
        except self.ERRORS as exc:
            raise ValueError(f"the fleet's database cannot answer now: {exc}") from None
        return FleetHistory.of([tuple(r) for r in rows[: q.limit]], len(rows) > q.limit)

    def zone_minutes(self, since_ns: int, until_ns: int) -> list[MinuteRow]:
        """People per zone per minute stored for minutes starting in [since, until], oldest first."""
        sql = f"SELECT minute_ns, zone, people FROM zone_minutes WHERE minute_ns >= {self.MARK} AND minute_ns <= " \
              f"{self.MARK} ORDER BY minute_ns, zone"
        try:
            with self._lock:
                return [(int(t), str(z), int(n)) for t, z, n in self._select(sql, [since_ns, until_ns])]  # type: ignore[call-overload]
        except self.ERRORS as exc:
            raise ValueError(f"the fleet's database cannot answer now: {exc}") from None

    def close(self) -> None:
        self.flush()
        with self._lock:
            self._db.close()
