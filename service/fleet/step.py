"""``fusewatch fleet``: the fleet's server as a step. Every robot's ``obstacles`` (its people in
the map frame) and ``people`` (their temperature, confidence) in; one view of the fleet out on
``fusewatch/<fleet>/people`` at ``rate_hz``, zone events on ``fusewatch/<fleet>/events``, the
sightings kept in the database; ``q/people`` (now) and ``q/history`` (stored) answered.

A robot's status comes from its supervisor's liveliness token (gone the moment it goes) and from
its messages (stale when they stop); its degraded conditions from its processes' health.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from schemas import (
    ConfigSnapshot,
    FleetPeople,
    FleetPerson,
    FleetRobot,
    FleetSighting,
    Header,
    Health,
    Message,
    Obstacles,
    People,
    Person,
    RobotPose,
    ZoneEvent,
    ZoneMinute,
    ZoneMinutes,
)
from service import keys
from service.bus import GONE
from service.config.fleet import EVENTS, FleetSettings
from service.fleet.history import History, Row, parse_query
from service.fleet.merge import FleetMerger, FleetTrack, Sighting
from service.fleet.zones import Zones
from service.runtime.step import Answer, Context, Emit, Foreign, Step

logger = logging.getLogger(__name__)

Q_HISTORY = "q/history"
Q_ZONES = "q/zones"
MINUTE_NS = 60_000_000_000
PURGE_EVERY_S = 600.0


@dataclass
class Budget:
    """A token bucket: ``rate`` messages a second, a second's worth in hand at most."""

    rate: float
    tokens: float = 0.0
    last_ns: int = 0

    def take(self, now_ns: int) -> bool:
        dt = max(0.0, (now_ns - self.last_ns) / 1e9)
        self.tokens = min(self.rate, self.tokens + dt * self.rate) if self.last_ns else self.rate
        self.last_ns = max(self.last_ns, now_ns)
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


@dataclass
class RobotState:
    alive: bool = False
    last_ns: int = 0
    people: dict[int, Person] = field(default_factory=dict)  # its last people message, by track id
    pose: RobotPose | None = None  # its live pose, from its localisation (the `pose` key)
    placed_at: tuple[float, float, float] | None = None  # else where its obstacles say it is
    degraded: dict[str, list[str]] = field(default_factory=dict)  # by process
    unplaced: int = 0  # obstacles messages in its base frame: no map pose, so not in the fleet's view
    budgets: dict[str, Budget] = field(default_factory=dict)  # by key
    shed: int = 0  # messages beyond robot_rate_hz, dropped
    seqs: dict[str, int] = field(default_factory=dict)  # the last sequence number of each of its keys
    lost: int = 0  # its messages that never came: the gaps in their sequence numbers


def sequence_gap(last: dict[str, int], key: str, seq: int) -> int:
    """How many messages on ``key`` of one robot never came before this one (each publisher
    numbers its messages; a lower number than the last is a publisher started afresh)."""
    prev, last[key] = last.get(key), seq
    return seq - prev - 1 if prev is not None and seq > prev else 0


class FleetStep(Step):
    def __init__(self, fs: FleetSettings, history: History) -> None:
        super().__init__()
        self.fs, self.history = fs, history
        ports = fs.ports()
        self.inputs, self.outputs = ports.inputs, ports.outputs
        self.rate_hz = fs.rate_hz
        self.merger = FleetMerger(fs.gate_m, fs.gate_mps, fs.merge_after_s, fs.stale_after_s)
        self.zones = Zones(fs.zones)
        self.robots: dict[str, RobotState] = {}
        self._rows: list[Row] = []
        self._last_flush_ns = self._last_purge_ns = 0
        self._now: FleetPeople = FleetPeople(people=[], robots=[])
        self._minute = 0  # the minute being counted (its start, ns) ...
        self._in_minute: dict[str, set[int]] = {}  # ... and who was in each zone during it

    def join(self, session_id: str) -> Foreign:
        return Foreign(watches=(keys.key(self.fs.robots, keys.alive("supervisor")),))

    def on_sample(self, key: str, payload: bytes, attachment: bytes | None, ctx: Context) -> list[Emit]:
        robot = key.split("/", 2)[1]  # fusewatch/<robot>/alive/supervisor
        if robot != self.fs.name:
            self.robots.setdefault(robot, RobotState()).alive = payload != GONE
        return []

    def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
        if isinstance(body, Health):  # of a robot it knows: a tool's health (status, a dashboard) makes none
            if header.robot in self.robots:
                self.robots[header.robot].degraded[body.process] = body.degraded
            return []
        r = self.robots.setdefault(header.robot, RobotState())
        r.lost += sequence_gap(r.seqs, key, header.seq)
        # by the robot's own capture stamps, not by when the step gets to them (a backlog is no flood)
        if isinstance(body, (People, Obstacles)) and not self._budget(r, key).take(header.stamp_ns):
            r.shed += 1
            return []
        if isinstance(body, People):
            r.people = {p.id: p for p in body.people}
            r.last_ns = max(r.last_ns, ctx.now_ns)
        elif isinstance(body, Obstacles):
            r.last_ns = max(r.last_ns, ctx.now_ns)
            if body.robot_pose is not None and r.pose is None:  # its map_pose (a live pose comes on `pose`)
                r.placed_at = body.robot_pose
            if body.frame != "map":
                r.unplaced += 1
                return []
            self._observe(header.robot, r, body, header.stamp_ns)
        elif isinstance(body, RobotPose):
            r.pose = body
        return []

    def _budget(self, r: RobotState, key: str) -> Budget:
        return r.budgets.setdefault(key, Budget(self.fs.robot_rate_hz))

    def _observe(self, robot: str, r: RobotState, body: Obstacles, stamp_ns: int) -> None:
        seen = []
        for o in body.obstacles:
            p = r.people.get(o.id)
            v = np.array(o.velocity_mps) if o.velocity_mps is not None else None
            seen.append(Sighting(robot, o.id, np.array(o.center_m), v, stamp_ns,
                                 confidence=p.confidence if p else 1.0, temperature_c=p.temperature_c if p else None))
        self.merger.observe(robot, seen)
        for s in seen:
            fid = self.merger.fleet_id(robot, s.id)
            if fid is None:
                continue
            vx, vy = (float(s.velocity[0]), float(s.velocity[1])) if s.velocity is not None else (None, None)
            self._rows.append((s.stamp_ns, robot, s.id, fid, float(s.xy[0]), float(s.xy[1]), vx, vy, s.temperature_c))

    def on_tick(self, tick: int, ctx: Context) -> list[Emit]:
        tracks = self.merger.people(ctx.now_ns)
        ids = [t.id for t in tracks]
        xy = np.array([t.xy(ctx.now_ns) for t in tracks]).reshape(-1, 2)
        zones, events = self.zones.look(ids, xy)
        people = [self._person(t, xy[i], zones.get(t.id, [])) for i, t in enumerate(tracks)]
        self._now = FleetPeople(people=people, robots=self._robots(ctx.now_ns), zones=self.zones.counts())
        self.history.add(self._rows, [(ctx.now_ns, z, p, k) for p, z, k in events], self._count_minute(ctx.now_ns, zones))
        self._rows = []
        self._store(ctx.now_ns)
        self.info.update(robots=len(self.robots), people=len(people), written=self.history.written,
                         waiting=len(self.history.pending), dropped=self.history.dropped,
                         shed=sum(r.shed for r in self.robots.values()),
                         shedding=",".join(sorted(n for n, r in self.robots.items() if r.shed)),
                         lost=sum(r.lost for r in self.robots.values()),
                         losing=",".join(sorted(n for n, r in self.robots.items() if r.lost)))
        out = [Emit(keys.PEOPLE, self._now, ctx.now_ns, frame_id="map")]
        return out + [Emit(EVENTS, ZoneEvent(zone=z, person=p, kind=k, stamp_ns=ctx.now_ns), ctx.now_ns)  # type: ignore[arg-type]
                      for p, z, k in events]

    def _count_minute(self, now_ns: int, zones: dict[int, list[str]]) -> list[tuple[int, str, int]]:
        """Who is in each zone this minute; the minute's counts once the next one starts."""
        minute = now_ns - now_ns % MINUTE_NS
        done: list[tuple[int, str, int]] = []
        if minute != self._minute:
            if self._minute:
                done = [(self._minute, z, len(self._in_minute.get(z, set()))) for z in self.zones.names]
            self._minute, self._in_minute = minute, {}
        for person, names in zones.items():
            for z in names:
                self._in_minute.setdefault(z, set()).add(person)
        return done

    def _store(self, now_ns: int) -> None:
        """Write the batch when one is due; purge what is older than keep_days now and then."""
        if now_ns - self._last_flush_ns >= self.fs.batch_s * 1e9:
            self._last_flush_ns = now_ns
            error = self.history.flush()
            if error and "database" not in self.degraded:
                logger.error("fleet: the database would not take %d sightings (kept in memory, up to %d): %s",
                             len(self.history.pending), self.history.memory_rows, error)
            if error:
                self.info["database_error"] = error
            else:
                self.info.pop("database_error", None)
            self.flag("database", error is not None)
        if now_ns - self._last_purge_ns >= PURGE_EVERY_S * 1e9:
            self._last_purge_ns = now_ns
            self.history.purge(now_ns - int(self.fs.keep_days * 86400e9))

    def _person(self, t: FleetTrack, xy: np.ndarray, zones: list[str]) -> FleetPerson:
        ms = list(t.members.values())
        v = t.velocity()
        warm = [m for m in ms if m.temperature_c is not None]
        temperature = max(warm, key=lambda m: m.confidence).temperature_c if warm else None
        miss = float(np.prod([1.0 - m.confidence for m in ms]))
        return FleetPerson(id=t.id, position_m=(float(xy[0]), float(xy[1])),
                           velocity_mps=(float(v[0]), float(v[1])) if v is not None else None,
                           temperature_c=temperature, confidence=1.0 - miss, zones=zones, last_seen_ns=t.last_ns(),
                           seen_by=[FleetSighting(robot=m.robot, id=m.id, stamp_ns=m.stamp_ns) for m in ms])

    def _robots(self, now_ns: int) -> list[FleetRobot]:
        out = []
        for name, r in sorted(self.robots.items()):
            heard = now_ns - r.last_ns <= self.fs.stale_after_s * 2e9
            status = "live" if r.alive and heard else "stale" if r.alive or heard else "gone"
            pose = (r.pose.x_m, r.pose.y_m, r.pose.yaw_rad) if r.pose else r.placed_at
            degraded = sorted({d for ds in r.degraded.values() for d in ds} | ({"no-map-pose"} if r.unplaced else set()))
            out.append(FleetRobot(robot=name, status=status, last_seen_ns=r.last_ns, pose=pose,  # type: ignore[arg-type]
                                  people=len(r.people), degraded=degraded))
        return out

    def queries(self) -> Mapping[str, Answer]:
        return {keys.Q_PEOPLE: self._q_people, Q_HISTORY: self._q_history, Q_ZONES: self._q_zones,
                keys.Q_CONFIG: self._q_config}

    def _q_zones(self, params: str) -> list[Emit]:
        """People per zone per minute (``since=…;until=…``, the last hour by default), the minute
        under way included."""
        q = parse_query(params)
        rows = self.history.zone_minutes(q.since_ns, q.until_ns)
        if q.since_ns <= self._minute <= q.until_ns:
            rows += [(self._minute, z, len(self._in_minute.get(z, set()))) for z in self.zones.names]
        minutes = [ZoneMinute(minute_ns=t, zone=z, people=n) for t, z, n in rows]
        return [Emit(Q_ZONES, ZoneMinutes(minutes=minutes), q.until_ns)]

    def _q_config(self, params: str) -> list[Emit]:
        """Its ``[fleet]`` section (the zones' polygons, for a dashboard's map)."""
        return [Emit(keys.Q_CONFIG, ConfigSnapshot(config={"fleet": self.fs.model_dump(mode="json")}), 0)]

    def _q_people(self, params: str) -> list[Emit]:
        return [Emit(keys.PEOPLE, self._now, max([p.last_seen_ns for p in self._now.people], default=0), frame_id="map")]

    def _q_history(self, params: str) -> list[Emit]:
        q = parse_query(params)
        return [Emit(Q_HISTORY, self.history.sightings(q), q.until_ns, frame_id="map")]

    def close(self) -> None:
        self.history.close()
