"""Detection worker: fused frames (+ radar targets) -> People on ``people``; serves q/people.

Loop: radar targets and laser scans are kept as the latest of each; every fused frame runs the
pipeline and publishes. A source that goes quiet is reported in health and in each person's
``degraded``.
"""

from __future__ import annotations

import logging
import math
import time

from schemas import FusedFrame, Header, LaserScan, Obstacle, Obstacles, People, RadarTargets
from service import keys
from service.detect.camera import CameraPose
from service.detect.history import PeopleHistory, parse_window
from service.detect.pipeline import DetectionPipeline
from service.node import Node

logger = logging.getLogger(__name__)


def run(node: Node) -> None:
    dc = node.cfg.workers.detect
    rgbd = node.cfg.workers.fusion.rgbd
    pose = CameraPose(**dc.camera.model_dump())
    lm = dc.laser_mount
    pipeline = DetectionPipeline(dc, pose, rgb_name=rgbd, thermal_name=node.cfg.workers.fusion.thermal,
                                 laser_pose=CameraPose(x_m=lm.x_m, y_m=lm.y_m, height_m=lm.z_m, yaw_rad=lm.yaw_rad))
    fused_sub = node.bus.subscribe(keys.fused(rgbd), FusedFrame, depth=1)
    radar_sub = node.bus.subscribe(keys.RADAR_TARGETS, RadarTargets, depth=4) if dc.radar_targets else None
    laser_sub = node.bus.subscribe(keys.raw("laser", dc.laser), LaserScan, depth=2) if dc.laser else None
    pub = node.bus.publisher(keys.PEOPLE, People)
    obstacles_pub = node.bus.publisher(keys.OBSTACLES, Obstacles)
    history = PeopleHistory(dc.history_s)
    radar: RadarTargets | None = None
    scan: LaserScan | None = None
    last_seen: dict[str, float] = {}
    start = time.monotonic()

    def latest(_params: str):
        item = history.latest()
        return (item[1], item[0]) if item else (People(people=[]), Header(robot=node.cfg.robot, source=node.name, stamp_ns=time.time_ns()))

    def window(params: str) -> list[tuple[People, Header]]:
        return [(people, header) for header, people in history.window(*parse_window(params))]

    node.bus.queryable(keys.Q_PEOPLE, latest)
    node.bus.queryable(keys.Q_PEOPLE_HISTORY, window)

    while not node.stop.is_set():
        for ev in node.bus.events(timeout=0.5):
            last_seen[ev.sub.name] = time.monotonic()
            if ev.sub is radar_sub:
                radar = ev.body
                continue
            if ev.sub is laser_sub:
                scan = ev.body
                continue
            frame: FusedFrame = ev.body
            stale = _stale(node, last_seen, start, radar_sub, laser_sub, frame)
            people = pipeline.step(frame, ev.header.stamp_ns, radar if "radar" not in stale else None, stale,
                                   scan if "laser" not in stale else None)
            header = pub.put(people, ev.header.stamp_ns, frame_id=ev.header.frame_id, stages=ev.header.stages)
            history.add(header, people)
            obstacles_pub.put(obstacles(people, dc), ev.header.stamp_ns)
            t = pipeline.times
            node.observe("detect", t.detect_s)
            node.observe("attributes", t.attributes_s)
            node.observe("track", t.track_s)
            node.observe("capture_to_people", (time.time_ns() - ev.header.stamp_ns) / 1e9)
            node.info["people"] = len(people.people)
        if time.monotonic() - last_seen.get(fused_sub.name, start) > dc.stale_after_s:
            node.degraded.add("fused-stale")
        else:
            node.degraded.discard("fused-stale")


def obstacles(people: People, dc) -> Obstacles:
    """People as circular virtual obstacles (camera-laser-fusion-amr-fleet.txt): in the fleet's map
    frame when the robot's pose is configured, else in the base frame."""
    pose = dc.map_pose
    c, s = (math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)) if pose else (1.0, 0.0)
    ox, oy = (pose.x_m, pose.y_m) if pose else (0.0, 0.0)
    out = []
    for p in people.people:
        if p.position_m is None:
            continue
        x, y = p.position_m[0], p.position_m[1]
        v = p.velocity_mps
        out.append(Obstacle(id=p.id, center_m=(ox + c * x - s * y, oy + s * x + c * y), radius_m=dc.safety_radius_m,
                            velocity_mps=(c * v[0] - s * v[1], s * v[0] + c * v[1]) if v else None))
    return Obstacles(frame="map" if pose else "base", obstacles=out)


def _stale(node: Node, last_seen: dict[str, float], start: float, radar_sub, laser_sub, frame: FusedFrame) -> list[str]:
    """Expected sources that are missing or quiet, for health and for each person."""
    now = time.monotonic()
    limit = node.cfg.workers.detect.stale_after_s
    out = []
    if frame.thermal_c is None:
        out.append("thermal")
    for name, sub in (("radar", radar_sub), ("laser", laser_sub)):
        if sub is not None and now - last_seen.get(sub.name, start) > limit:
            out.append(name)
    for name in ("thermal", "radar", "laser"):
        if name in out:
            node.degraded.add(f"{name}-stale")
        else:
            node.degraded.discard(f"{name}-stale")
    return out
