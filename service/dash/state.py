"""What the dashboard knows: the latest message of each kind, per robot. Zenoh callbacks only store."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, TypeVar

import cv2
import numpy as np
import zenoh

from schemas import (
    FleetPeople,
    FusedFrame,
    Health,
    Message,
    People,
    RadarTargets,
    RangeDopplerMap,
    SchemaError,
    Terrain,
    decode,
)
from service import keys
from service.config.fleet import FLEET_NAME
from service.dash.graph_view import live_graph
from service.graph import Graph

M = TypeVar("M", bound=Message)


@dataclass
class RobotState:
    people: tuple[int, People] | None = None  # (receive time ns, message)
    health: dict[str, Health] = field(default_factory=dict)
    health_seen: dict[str, int] = field(default_factory=dict)
    radar: RadarTargets | None = None
    terrain: tuple[int, Terrain] | None = None  # (receive time ns, message)
    fused_raw: bytes | None = None  # decoded only when an image is asked for
    rdmap_raw: bytes | None = None
    graph: Graph | None = None  # from the robot's q/config, once asked (graph_view.py)
    seq: int = 0


@dataclass
class FleetView:
    """What the fleet's server publishes (`fusewatch fleet`), for the fleet page."""

    people: tuple[int, FleetPeople] | None = None  # (receive time ns, message)
    zones: dict[str, list[list[float]]] = field(default_factory=dict)  # polygons, from its q/config


class DashState:
    def __init__(self, fleet_name: str = FLEET_NAME) -> None:
        self.fleet_name = fleet_name  # its keys are the fleet's, not a robot's
        self.fleet = FleetView()
        self.robots: dict[str, RobotState] = {}
        self.lock = threading.Lock()
        self.changed = threading.Condition(self.lock)
        self.bad = 0
        self.fused_wanted = 0.0  # monotonic time a page last asked for the fused image

    def robot(self, name: str) -> RobotState:
        r = self.robots.get(name)
        if r is None:
            r = self.robots[name] = RobotState()
        return r

    def on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        robot = keys.robot_of(key)
        rest = key.split("/", 2)[2] if key.count("/") >= 2 else ""
        payload = sample.payload.to_bytes()
        if robot == self.fleet_name:
            self._on_fleet(payload)
            return
        with self.lock:
            r = self.robot(robot)
            try:
                if rest.startswith("fused/"):
                    r.fused_raw = payload
                    return
                if rest == keys.RADAR_RDMAP:
                    r.rdmap_raw = payload
                    return
                env = decode(payload)
            except SchemaError:
                self.bad += 1
                return
            if isinstance(env.body, People):
                r.people = (time.time_ns(), env.body)
            elif isinstance(env.body, Health):
                r.health[env.body.process] = env.body
                r.health_seen[env.body.process] = time.time_ns()
            elif isinstance(env.body, RadarTargets):
                r.radar = env.body
            elif isinstance(env.body, Terrain):
                r.terrain = (time.time_ns(), env.body)
            r.seq += 1
            self.changed.notify_all()

    def _on_fleet(self, payload: bytes) -> None:
        try:
            env = decode(payload)
        except SchemaError:
            with self.lock:
                self.bad += 1
            return
        if isinstance(env.body, FleetPeople):
            with self.lock:
                self.fleet.people = (time.time_ns(), env.body)
                self.changed.notify_all()

    def fleet_snapshot(self) -> dict[str, Any]:
        """A JSON-ready view of the fleet: its people, robots, zones (with their polygons)."""
        now = time.time_ns()
        with self.lock:
            out: dict[str, Any] = {"now_ns": now, "fleet": self.fleet_name, "polygons": self.fleet.zones}
            if self.fleet.people is not None:
                t, f = self.fleet.people
                out.update(age_s=(now - t) / 1e9, **f.model_dump(mode="json"))
        return out

    def snapshot(self, robot: str | None) -> dict[str, Any]:
        """A JSON-ready view of one robot (or the first one known)."""
        now = time.time_ns()
        with self.lock:
            names = sorted(self.robots)
            name = robot if robot in self.robots else (names[0] if names else None)
            out: dict[str, Any] = {"robots": names, "robot": name, "now_ns": now}
            if name is None:
                return out
            r = self.robots[name]
            if r.people is not None:
                t, p = r.people
                out["people_age_s"] = (now - t) / 1e9
                out["people"] = [x.model_dump() for x in p.people]
            out["health"] = [{**h.model_dump(exclude={"info"}), "age_s": (now - r.health_seen[n]) / 1e9}
                             for n, h in sorted(r.health.items())]
            out["radar"] = [t.model_dump() for t in r.radar.targets] if r.radar else []
            if r.terrain is not None:
                t, terrain = r.terrain
                out["terrain_age_s"] = (now - t) / 1e9
                out["terrain"] = terrain.model_dump(exclude={"mask_png"})
            if r.graph is not None:
                out["graph"] = live_graph(r.graph, r.health, {n: (now - t) / 1e9 for n, t in r.health_seen.items()})
            out["seq"] = r.seq
        return out

    def _pick(self, robot: str | None) -> RobotState | None:
        """The asked-for robot, else the first one known (call with the lock held)."""
        if robot in self.robots:
            return self.robots[robot]
        return self.robots[sorted(self.robots)[0]] if self.robots else None

    def fused_jpeg(self, robot: str | None) -> bytes | None:
        with self.lock:
            r = self._pick(robot)
            if r is None:
                return None
            raw, people = r.fused_raw, (r.people[1] if r.people else None)
        f = _decoded(raw, FusedFrame)
        return render_fused(f, people) if f is not None else None

    def rdmap_png(self, robot: str | None) -> bytes | None:
        with self.lock:
            r = self._pick(robot)
            raw = r.rdmap_raw if r else None
        m = _decoded(raw, RangeDopplerMap)
        if m is None:
            return None
        img = cv2.applyColorMap(np.clip(m.power_db * 6, 0, 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
        img = cv2.resize(img.transpose(1, 0, 2)[::-1], (240, 320), interpolation=cv2.INTER_NEAREST)  # range up
        ok, buf = cv2.imencode(".png", img)
        return buf.tobytes() if ok else None

    def terrain_png(self, robot: str | None) -> bytes | None:
        """The latest vegetation mask, green on black (a panorama: bearing across)."""
        with self.lock:
            r = self._pick(robot)
            png = r.terrain[1].mask_png if r and r.terrain else None
        if png is None:
            return None
        mask = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
        if mask is None:
            return None
        img = np.zeros(mask.shape + (3,), np.uint8)
        img[mask > 0] = (70, 200, 70)
        ok, buf = cv2.imencode(".png", img)
        return buf.tobytes() if ok else None


def _decoded(raw: bytes | None, cls: type[M]) -> M | None:
    """The stored payload as a message, or None when there is none or it does not decode."""
    if raw is None:
        return None
    try:
        return decode(raw, cls).body
    except SchemaError:
        return None


def render_fused(f: FusedFrame, people: People | None) -> bytes | None:
    """The colour image with the registered thermal blended in (where it exists) and the boxes."""
    img = f.color.copy()
    if f.thermal_c is not None:
        t = np.nan_to_num(f.thermal_c, nan=0.0)
        heat = cv2.applyColorMap(np.clip((t - 20.0) * 12.0, 0, 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
        warm = (t > 26.0)[..., None]
        img = np.where(warm, cv2.addWeighted(img, 0.45, heat, 0.55, 0), img)
    for p in (people.people if people else []):
        if p.bbox is None:
            continue
        x, y, w, h = (int(v) for v in p.bbox)
        cv2.rectangle(img, (x, y), (x + w, y + h), (60, 220, 60), 2)
        label = f"#{p.id} {p.distance_m:.1f}m" if p.distance_m is not None else f"#{p.id}"
        if p.temperature_c is not None:
            label += f" {p.temperature_c:.1f}C"
        cv2.putText(img, label, (x, max(12, y - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (60, 220, 60), 1, cv2.LINE_AA)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 75])
    return buf.tobytes() if ok else None
