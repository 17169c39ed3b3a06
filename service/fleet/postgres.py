"""The fleet's history in PostgreSQL (``[fleet] database = "postgresql://user@host/db"``), for a
fleet whose history several machines read or that outgrows one file.

The same tables and queries as SQLite's (service/fleet/history.py); batches go in by COPY. A
lost connection is tried again with a back-off (1 s, doubling to 30 s); meanwhile the batches
wait in memory up to ``memory_rows`` (the overflow counted) and queries are answered with an
error that says so.
"""

from __future__ import annotations

import re
import time

import psycopg

from service.fleet.history import SCHEMA, EventRow, History, MinuteRow, Row

BACKOFF_S = (1.0, 30.0)  # first retry, longest wait between retries
PG_SCHEMA = SCHEMA.replace("INTEGER", "BIGINT").replace("REAL", "DOUBLE PRECISION")


def _redacted(url: str) -> str:
    """The address without its password (it goes into logs and health)."""
    return re.sub(r"//([^:/@]+):[^@/]*@", r"//\1:***@", url)


class PostgresHistory(History):
    ERRORS = (psycopg.Error,)
    MARK = "%s"

    def __init__(self, url: str, memory_rows: int = 200_000) -> None:
        self._conn: psycopg.Connection[tuple[object, ...]] | None = None
        self._retry_at = 0.0
        self._backoff = BACKOFF_S[0]
        super().__init__(url, memory_rows)

    def where(self) -> str:
        return _redacted(self.path)

    def _open(self) -> None:
        self._connect()  # at start a database that is not there is an error (one line), not a wait

    def _connect(self) -> psycopg.Connection[tuple[object, ...]]:
        conn = psycopg.connect(self.path, connect_timeout=5, autocommit=True)
        with conn.cursor() as cur:
            for statement in filter(str.strip, PG_SCHEMA.split(";")):
                cur.execute(statement)
        self._conn, self._backoff = conn, BACKOFF_S[0]
        return conn

    def _ready(self) -> psycopg.Connection[tuple[object, ...]]:
        """The connection, or a new one once the back-off allows (else the error of waiting)."""
        if self._conn is not None and not self._conn.closed:
            return self._conn
        if time.monotonic() < self._retry_at:
            raise psycopg.OperationalError(f"not connected; trying again in {self._retry_at - time.monotonic():.0f} s")
        try:
            return self._connect()
        except psycopg.Error:
            self._retry_at = time.monotonic() + self._backoff
            self._backoff = min(BACKOFF_S[1], self._backoff * 2)
            raise

    def _lost(self, exc: psycopg.Error) -> None:
        if isinstance(exc, psycopg.OperationalError) and self._conn is not None:
            self._conn.close()
            self._conn = None

    def _write(self, rows: list[Row], events: list[EventRow], minutes: list[MinuteRow]) -> None:
        conn = self._ready()
        try:
            with conn.transaction(), conn.cursor() as cur:
                with cur.copy("COPY sightings FROM STDIN") as copy:
                    for row in rows:
                        copy.write_row(row)
                with cur.copy("COPY events FROM STDIN") as copy:
                    for event in events:
                        copy.write_row(event)
                with cur.copy("COPY zone_minutes FROM STDIN") as copy:
                    for minute in minutes:
                        copy.write_row(minute)
        except psycopg.Error as exc:
            self._lost(exc)
            raise

    def _run(self, sql: str, args: list[object], fetch: bool) -> list[tuple[object, ...]]:
        conn = self._ready()
        try:
            with conn.cursor() as cur:
                cur.execute(sql, args)
                return cur.fetchall() if fetch else []
        except psycopg.Error as exc:
            self._lost(exc)
            raise

    def _select(self, sql: str, args: list[object]) -> list[tuple[object, ...]]:
        return self._run(sql, args, fetch=True)

    def _delete(self, sql: str, args: list[object]) -> None:
        self._run(sql, args, fetch=False)

    def close(self) -> None:
        self.flush()
        with self._lock:
            if self._conn is not None:
                self._conn.close()
