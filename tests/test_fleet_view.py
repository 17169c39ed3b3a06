"""The fleet as one picture (`fusewatch fleet`): every robot's people in one map, a person seen by
two robots one fleet person, the sightings in SQLite, zones with their events, robots that go."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from schemas import (
    FleetHistory,
    FleetPeople,
    FleetRecord,
    Header,
    Health,
    Obstacle,
    Obstacles,
    People,
    Person,
    ZoneEvent,
    ZoneMinutes,
    decode,
    encode,
)
from service.fleet.history import History, HistoryQuery, parse_query
from service.fleet.merge import FleetMerger, Sighting
from tests.conftest import ROOT, free_endpoint, free_port, listening, session, wait_for

S = 1_000_000_000



def found(h: Any, q: HistoryQuery) -> tuple[list[FleetRecord], bool]:
    """A history's answer one sighting at a time (the wire's FleetHistory is by column)."""
    answer = h.sightings(q)
    return answer.records(), answer.truncated

def _initdb() -> str | None:
    """Debian's PostgreSQL server programs (.ci/run installs the package), wherever they are."""
    import glob
    import shutil

    return shutil.which("initdb") or next(iter(sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), reverse=True)), None)


class Postgres:
    """A real PostgreSQL server of the test's own: its own cluster in a temporary folder, on a free
    port of loopback, run as the postgres user when the tests run as root (the server refuses root)."""

    def __init__(self) -> None:
        import os
        import pwd
        import tempfile

        from service.bus import free_port

        initdb = _initdb()
        assert initdb is not None
        self.bin = Path(initdb).parent
        self.dir = Path(tempfile.mkdtemp(prefix="fusewatch-pg-", dir="/tmp"))
        self.port = free_port()
        self.prefix: list[str] = []
        if os.geteuid() == 0:
            pw = pwd.getpwnam("postgres")
            os.chown(self.dir, pw.pw_uid, pw.pw_gid)
            self.prefix = ["runuser", "-u", "postgres", "--"]
        self._run(str(self.bin / "initdb"), "-D", str(self.dir / "data"), "-U", "fusewatch", "--auth=trust", "-E", "UTF8")
        self.start()
        self.url = f"postgresql://fusewatch@127.0.0.1:{self.port}/postgres"

    def _run(self, *args: str) -> None:
        r = subprocess.run([*self.prefix, *args], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr

    def start(self) -> None:
        self._run(str(self.bin / "pg_ctl"), "-D", str(self.dir / "data"), "-l", str(self.dir / "log"), "-w", "-o",
                  f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1 -c fsync=off", "start")

    def stop(self) -> None:
        self._run(str(self.bin / "pg_ctl"), "-D", str(self.dir / "data"), "-m", "fast", "-w", "stop")


@pytest.fixture(scope="module")
def postgres():
    if _initdb() is None:
        pytest.skip("Debian's postgresql is not installed (.ci/run installs it)")
    server = Postgres()
    yield server
    try:
        server.stop()
    except AssertionError:
        pass


def seen(robot: str, tid: int, x: float, y: float, t_s: float, v: tuple[float, float] | None = (0.5, 0.0)) -> Sighting:
    return Sighting(robot, tid, np.array([x, y]), np.array(v) if v else None, int(t_s * S))


def test_one_person_seen_by_two_robots_is_one_fleet_person_and_two_people_stay_two() -> None:
    m = FleetMerger(gate_m=0.7, gate_mps=1.0)
    for k in range(10):
        t = k * 0.1
        m.observe("alpha", [seen("alpha", 4, 1.0 + 0.5 * t, 2.0, t), seen("alpha", 5, 1.0, 5.0, t, (0.0, 0.0))])
        m.observe("bravo", [seen("bravo", 9, 1.1 + 0.5 * t, 2.1, t)])  # alpha's 4, from elsewhere, 14 cm off
    people = m.people(int(0.95 * S))
    assert len(people) == 2
    both = next(p for p in people if len(p.members) == 2)
    assert set(both.members) == {("alpha", 4), ("bravo", 9)}
    assert np.allclose(both.xy(int(0.9 * S)), [1.5, 2.05], atol=0.06)
    # one robot's two tracks are two people however near: it tells them apart
    m2 = FleetMerger()
    m2.observe("alpha", [seen("alpha", 1, 0.0, 0.0, 0), seen("alpha", 2, 0.3, 0.0, 0)])
    assert len(m2.people(0)) == 2


def test_two_robots_that_first_disagree_are_merged_once_they_agree_and_ids_stay() -> None:
    m = FleetMerger(gate_m=0.7, gate_mps=1.0, merge_after_s=0.3)
    m.observe("alpha", [seen("alpha", 1, 0.0, 0.0, 0)])
    m.observe("bravo", [seen("bravo", 7, 1.5, 0.0, 0)])  # too far to be the same, yet
    assert len(m.people(0)) == 2
    first = m.fleet_id("alpha", 1)
    for k in range(1, 8):  # bravo's error shrinks: within the gate from 0.1 s on
        t = k * 0.1
        m.observe("alpha", [seen("alpha", 1, 0.5 * t, 0.0, t)])
        m.observe("bravo", [seen("bravo", 7, 0.5 * t + 0.3, 0.0, t)])
        m.people(int(t * S))
    assert len(m.people(int(0.7 * S))) == 1 and m.fleet_id("bravo", 7) == first  # into the older id
    # a track that walks off from the rest of its person leaves it
    m.observe("bravo", [seen("bravo", 7, 4.0, 0.0, 0.8)])
    assert m.fleet_id("bravo", 7) != first and len(m.people(int(0.8 * S))) == 2
    # a robot's track not in its next message is no longer its sighting; stale ones go too
    m.observe("bravo", [])
    assert m.fleet_id("bravo", 7) is None
    assert m.people(int(3 * S)) == []


def test_postgres_keeps_the_same_history_and_a_lost_connection_loses_nothing(postgres: Postgres) -> None:
    """The same sightings and queries on a real PostgreSQL server; the server stopped: batches wait
    in memory (the bound's overflow counted), queries say the database cannot answer; started again,
    the next batch after the back-off writes everything that waited."""
    from service.fleet.history import open_history
    from service.fleet.postgres import PostgresHistory

    h = open_history(postgres.url, memory_rows=3000)
    assert isinstance(h, PostgresHistory)
    rows = [(k * S, "alpha" if k % 2 else "bravo", 1, 1, float(k % 10), 0.0, 0.5, 0.0, 36.5) for k in range(1000)]
    h.add(rows, [(5 * S, "aisle", 1, "entered")])
    assert h.flush() is None and h.written == 1000
    got, more = found(h, HistoryQuery(100 * S, 199 * S, robot="alpha", limit=1000))
    assert len(got) == 50 and not more and all(r.robot == "alpha" for r in got)
    near, _ = found(h, HistoryQuery(0, 1000 * S, near=(3.0, 0.0, 0.5)))
    assert near and all(r.position_m == (3.0, 0.0) for r in near)
    postgres.stop()
    h.add([(2000 * S + k, "alpha", 2, 2, 1.0, 1.0, None, None, None) for k in range(4000)])
    error = h.flush()
    assert error is not None and "127.0.0.1" in error and len(h.pending) == 3000 and h.dropped == 1000
    with pytest.raises(ValueError, match="cannot answer"):
        found(h, HistoryQuery(0, 3000 * S))
    postgres.start()
    wait_for(lambda: h.flush() is None, 10, step=0.5, what="the batch written once the server is back")
    assert h.written == 4000 and not h.pending
    assert len(found(h, HistoryQuery(2000 * S, 3000 * S, limit=5000))[0]) == 3000
    assert h.purge(3000 * S) is None and found(h, HistoryQuery(0, 3000 * S))[0] == []
    h.close()


def test_history_keeps_sightings_answers_by_time_robot_and_place_and_survives_a_full_database(tmp_path: Path) -> None:
    h = History(tmp_path / "fleet.db", memory_rows=3000)
    rows = [(k * S, "alpha" if k % 2 else "bravo", 1, 1, float(k % 10), 0.0, 0.5, 0.0, 36.5) for k in range(1000)]
    h.add(rows)
    assert h.flush() is None and h.written == 1000
    got, more = found(h, HistoryQuery(100 * S, 199 * S, robot="alpha", limit=1000))
    assert len(got) == 50 and not more and all(r.robot == "alpha" and 100 * S <= r.stamp_ns <= 199 * S for r in got)
    near, _ = found(h, HistoryQuery(0, 1000 * S, near=(3.0, 0.0, 0.5)))
    assert near and all(r.position_m == (3.0, 0.0) for r in near)
    few, more = found(h, HistoryQuery(0, 1000 * S, limit=10))
    assert len(few) == 10 and more and [r.stamp_ns for r in few] == sorted(r.stamp_ns for r in few)
    # full: the batch waits in memory, the oldest beyond the bound are dropped and counted
    pages = h._db.execute("PRAGMA page_count").fetchone()[0]
    h._db.execute(f"PRAGMA max_page_count = {pages}")
    big = [(2000 * S + k, "alpha", 2, 2, 1.0, 1.0, None, None, None) for k in range(4000)]
    h.add(big)
    error = h.flush()
    assert error is not None and "full" in error and str(tmp_path / "fleet.db") in error
    assert len(h.pending) == 3000 and h.dropped == 1000
    h._db.execute("PRAGMA max_page_count = 1073741823")
    assert h.flush() is None and h.written == 4000 and not h.pending
    assert h.purge(1500 * S) is None
    assert found(h, HistoryQuery(0, 1500 * S))[0] == []
    h.close()


def test_history_parameters_are_read_or_refused_with_a_reason() -> None:
    now = 10_000 * S
    q = parse_query("since=-60;robot=alpha;near=1,2,3;limit=5", now)
    assert q == HistoryQuery(now - 60 * S, now, "alpha", (1.0, 2.0, 3.0), 5)
    hour = parse_query("since=2026-12-24T10:00:00Z;until=2026-12-24T11:00:00+00:00", now)
    assert hour.until_ns - hour.since_ns == 3600 * S and hour.since_ns == 1798106400 * S
    for bad, why in (("since=yesterday", "ISO 8601"), ("near=1,2", "x,y,radius"), ("limit=0", "whole number"),
                     ("colour=red", "unknown parameter"), ("since=100;until=50", "before since"),
                     ("near=1,2,-1", "positive")):
        with pytest.raises(ValueError, match=why):
            parse_query(bad, now)


def test_a_self_crossing_zone_is_one_line_naming_the_file_and_the_zone(tmp_path: Path) -> None:
    cfg = tmp_path / "fleet.toml"
    cfg.write_text('[[fleet.zones]]\nname = "dock"\npolygon = [[0, 0], [2, 2], [2, 0], [0, 2]]\n')
    r = subprocess.run([sys.executable, "-m", "service.cli", "fleet", "--config", str(cfg)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and str(cfg) in lines[0] and "fleet.zones" in lines[0] and "dock" in lines[0], r.stderr
    assert "Self-intersection" in lines[0]
    cfg.write_text('[fleet]\ndatabase = "/proc/no-such/fleet.db"\n')  # a database it cannot open
    r = subprocess.run([sys.executable, "-m", "service.cli", "fleet", "--config", str(cfg)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith(f"{cfg}: fleet.database: /proc/no-such/fleet.db")
    cfg.write_text(f'[fleet]\ndatabase = "postgresql://fusewatch@127.0.0.1:{free_port()}/fleet"\n')  # nobody there
    r = subprocess.run([sys.executable, "-m", "service.cli", "fleet", "--config", str(cfg)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith(f"{cfg}: fleet.database: cannot connect"), r.stderr


FLEET_TOML = """\
[fleet]
database = "{db}"
rate_hz = 10
[[fleet.zones]]
name = "aisle"
polygon = [[0, 1], [4, 1], [4, 3], [0, 3]]
"""


class StandIn:
    """What a robot publishes for the fleet: its supervisor's token, people and obstacles (map)."""

    def __init__(self, z: zenoh.Session, robot: str, pose: tuple[float, float, float] | None = None) -> None:
        self.z, self.robot, self.seq, self.pose = z, robot, 0, pose
        self.token = z.liveliness().declare_token(f"fusewatch/{robot}/alive/supervisor")

    def publish(self, people: list[tuple[int, float, float, float | None]]) -> None:
        now = time.time_ns()
        self.seq += 1
        header = Header(robot=self.robot, source="detect", seq=self.seq, stamp_ns=now)
        ppl = People(people=[Person(id=i, stamp_ns=now, bbox=None, confidence=0.9, temperature_c=tc) for i, _, _, tc in people])
        obs = Obstacles(frame="map", obstacles=[Obstacle(id=i, center_m=(x, y), radius_m=0.5, velocity_mps=(0.0, 0.0))
                                                for i, x, y, _ in people], robot_pose=self.pose)
        self.z.put(f"fusewatch/{self.robot}/people", encode(ppl, header))
        self.z.put(f"fusewatch/{self.robot}/obstacles", encode(obs, header))


def _get(z: zenoh.Session, selector: str) -> list[zenoh.Reply]:
    return list(z.get(selector, timeout=5.0))


@pytest.mark.exclusive
def test_the_fleet_server_merges_two_robots_keeps_their_history_and_says_who_enters_and_who_goes(tmp_path, spawn) -> None:
    router = free_endpoint()
    spawn("router", "--listen", router, name="router")
    listening(router)
    cfg = tmp_path / "fleet.toml"
    cfg.write_text(FLEET_TOML.format(db=tmp_path / "fleet.db"))
    fleet = spawn("fleet", "--config", str(cfg), "--connect", router, name="fleet")
    views: list[FleetPeople] = []
    events: list[ZoneEvent] = []
    health: list[Health] = []
    lock = threading.Lock()
    with session(router) as z:

        def on_view(s: zenoh.Sample) -> None:
            with lock:
                views.append(decode(s.payload.to_bytes(), FleetPeople).body)

        z.declare_subscriber("fusewatch/fleet/people", on_view)
        z.declare_subscriber("fusewatch/fleet/events", lambda s: events.append(decode(s.payload.to_bytes(), ZoneEvent).body))
        z.declare_subscriber("fusewatch/fleet/health/fleet", lambda s: health.append(decode(s.payload.to_bytes(), Health).body))
        wait_for(lambda: health, 60, what="the fleet process's health")
        alpha, bravo = StandIn(z, "alpha"), StandIn(z, "bravo", pose=(4.0, 0.0, 1.57))  # bravo by its map_pose
        z.put("fusewatch/alpha/people", b"not a message")  # counted and dropped
        start = time.monotonic()
        while time.monotonic() - start < 3.0:  # alpha and bravo both see one person in the aisle, bravo another
            k = time.monotonic() - start
            alpha.publish([(3, 1.0 + 0.3 * k, 2.0, 36.2)])
            bravo.publish([(8, 1.05 + 0.3 * k, 2.1, None), (9, 6.0, 6.0, 35.0)])
            time.sleep(0.05)
        bravo.seq += 3  # three of bravo's people and obstacles messages lost on the way: counted by their numbers
        bravo.publish([(8, 1.05 + 0.3 * k, 2.1, None), (9, 6.0, 6.0, 35.0)])

        def merged() -> FleetPeople | None:
            with lock:
                v = views[-1] if views else None
            return v if v and len(v.people) == 2 else None

        view = wait_for(merged, 10, what="two fleet people from three tracks")
        assert isinstance(view, FleetPeople)
        shared = next(p for p in view.people if len(p.seen_by) == 2)
        assert {(s.robot, s.id) for s in shared.seen_by} == {("alpha", 3), ("bravo", 8)}
        assert shared.temperature_c == pytest.approx(36.2) and shared.zones == ["aisle"] and view.zones == {"aisle": 1}
        assert {r.robot: r.status for r in view.robots} == {"alpha": "live", "bravo": "live"}
        assert {r.robot: r.pose for r in view.robots} == {"alpha": None, "bravo": (4.0, 0.0, 1.57)}
        assert [(e.zone, e.person, e.kind) for e in events] == [("aisle", shared.id, "entered")]
        # now, as any robot or dashboard asks
        now = decode(_get(z, "fusewatch/fleet/q/people")[0].ok.payload.to_bytes(), FleetPeople).body
        assert len(now.people) == 2
        # the history: alpha's sightings, each of the fleet person alpha's track is part of
        time.sleep(1.0)  # a batch written
        past = decode(_get(z, "fusewatch/fleet/q/history?since=-60;robot=alpha")[0].ok.payload.to_bytes(), FleetHistory).body
        assert len(past.records()) >= 30 and {(r.robot, r.id, r.fleet_id) for r in past.records()} == {("alpha", 3, shared.id)}
        minutes = decode(_get(z, "fusewatch/fleet/q/zones?since=-120")[0].ok.payload.to_bytes(), ZoneMinutes).body
        assert [(m.zone, m.people) for m in minutes.minutes][-1:] == [("aisle", 1)]  # this minute, so far
        bad = _get(z, "fusewatch/fleet/q/history?near=1,2")[0]
        assert bad.err is not None and "x,y,radius" in bad.err.payload.to_string()
        # alpha goes (its token with it): said within 2 s, and its person leaves with it only when bravo stops too
        alpha.token.undeclare()
        gone_at = time.monotonic()

        def alpha_gone() -> bool:
            with lock:
                v = views[-1]
            return {r.robot: r.status for r in v.robots}.get("alpha") == "gone"

        wait_for(alpha_gone, 2.5, what="alpha marked gone")
        assert time.monotonic() - gone_at <= 2.5
        h = wait_for(lambda: health[-1] if health[-1].decode_errors else None, 5, what="the bad message counted")
        # that one alone (its own FleetPeople, on fusewatch/fleet/people, are not another robot's people)
        assert isinstance(h, Health) and h.decode_errors == {"people": 1} and fleet.popen.poll() is None
        assert (h.info["lost"], h.info["losing"]) == (6, "bravo")
    rows = sqlite3.connect(tmp_path / "fleet.db").execute("SELECT COUNT(*), COUNT(DISTINCT robot) FROM sightings").fetchone()
    assert rows[0] >= 100 and rows[1] == 2


def test_messages_lost_on_the_way_are_counted_by_each_keys_sequence_numbers() -> None:
    from service.fleet.step import sequence_gap

    last: dict[str, int] = {}
    gaps = [sequence_gap(last, key, seq) for key, seq in
            [("people", 1), ("people", 2), ("obstacles", 1), ("people", 5), ("obstacles", 2), ("people", 1)]]
    assert gaps == [0, 0, 0, 2, 0, 0]  # 3 and 4 lost; numbering from 1 again is a robot started afresh


def test_a_robot_at_its_rate_is_never_shed_and_one_at_ten_times_is_held_to_the_budget() -> None:
    """By the robot's own capture stamps: a backlog read at once is no flood."""
    from service.fleet.step import Budget

    steady, flood = Budget(60.0), Budget(60.0)
    kept_steady = sum(steady.take(int(k * S / 30)) for k in range(300))  # 10 s at 30 Hz
    kept_flood = sum(flood.take(int(k * S / 300)) for k in range(3000))  # 10 s at 300 Hz
    assert kept_steady == 300
    assert 600 <= kept_flood <= 660  # 60 a second, and the one second's worth it starts with


def test_people_per_zone_per_minute_are_counted_once_each_and_kept(tmp_path: Path) -> None:
    from service.config.fleet import FleetSettings, Zone
    from service.fleet.step import MINUTE_NS, FleetStep

    history = History(tmp_path / "fleet.db")
    step = FleetStep(FleetSettings(zones=[Zone(name="aisle", polygon=[(0, 0), (1, 0), (1, 1)]),
                                          Zone(name="dock", polygon=[(5, 5), (6, 5), (6, 6)])]), history)
    m0 = 1000 * MINUTE_NS
    assert step._count_minute(m0 + 1, {1: ["aisle"], 2: ["aisle", "dock"]}) == []
    assert step._count_minute(m0 + 2 * S, {1: ["aisle"], 3: ["aisle"]}) == []  # 1 again: counted once
    done = step._count_minute(m0 + MINUTE_NS, {})
    assert done == [(m0, "aisle", 3), (m0, "dock", 1)]
    history.add([], minutes=done)
    assert history.flush() is None and history.zone_minutes(m0, m0) == done


def test_the_history_exports_as_csv_and_parquet_for_analysis(tmp_path: Path) -> None:
    import csv

    import pyarrow.parquet as pq

    now = time.time_ns()
    h = History(tmp_path / "fleet.db")
    h.add([(now - k * S, "alpha" if k % 2 else "bravo", 3, 1, 1.5, 2.0, 0.5, None, 36.5 if k % 2 else None)
           for k in range(1, 101)])
    assert h.flush() is None
    h.close()
    cfg = tmp_path / "fleet.toml"
    cfg.write_text(f'[fleet]\ndatabase = "{tmp_path / "fleet.db"}"\n')
    for name in ("s.csv", "s.parquet"):
        r = subprocess.run([sys.executable, "-m", "service.cli", "fleet", "--config", str(cfg), "--export",
                            str(tmp_path / name), "--since", str(now - 60 * S - S // 2), "--robot-filter", "alpha"],
                           cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and "wrote 30 sightings" in r.stdout, r.stdout + r.stderr  # alpha's of that minute
    rows = list(csv.DictReader((tmp_path / "s.csv").open()))
    table = pq.read_table(tmp_path / "s.parquet").to_pylist()
    assert len(rows) == len(table) == 30 and {r["robot"] for r in rows} == {"alpha"}
    assert table[0]["temperature_c"] == 36.5 and table[0]["vy_mps"] is None and float(rows[0]["x_m"]) == 1.5
    assert abs(table[-1]["time_s"] - now / 1e9) < 61
