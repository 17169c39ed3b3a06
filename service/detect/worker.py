"""Detection worker: fused frames (+ radar targets, laser scans) -> People on ``people`` and
obstacles on ``obstacles``; serves q/people and q/people/history.

Radar targets and laser scans are kept as the latest of each; every fused frame runs the
pipeline. A source that goes quiet is reported in health (by the runner) and in each person's
``degraded``, and is not used while it is stale.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping

from schemas import FusedFrame, Header, LaserScan, Message, Obstacle, Obstacles, People, RadarTargets, RobotPose
from service import keys
from service.config import DetectWorker, FusewatchConfig
from service.config.kinds import worker
from service.detect.detectors.onnx import OnnxDetector
from service.detect.measurement.camera import CameraPose
from service.detect.pipeline import ImagePeople, RadarPeople, people_finder
from service.detect.tracking.history import PeopleHistory, parse_window
from service.runtime import Answer, Context, Emit, Step
from service.runtime.step import Input

MAX_LATENCY_S = 60.0  # beyond it (or below 0) a frame crossed a step of the wall clock: not a latency
logger = logging.getLogger(__name__)
OPTIONAL_SOURCES = ("radar", "laser")  # used when they are fresh; the frame's thermal is checked per frame


class DetectStep(Step):
    def __init__(self, dc: DetectWorker, rgbd: str, thermal: str, radar: str = "radar0",
                 radar_xy: tuple[float, float] = (0.0, 0.0), pose: Input | None = None) -> None:
        super().__init__()
        self.dc = dc
        self.pipeline = people_finder(dc, CameraPose.of(dc.camera), rgbd, thermal, CameraPose.of(dc.laser_mount),
                                      radar_xy, radar, dc.laser or "laser")
        ports = dc.wiring(frames=rgbd, pose=pose)
        self.inputs, self.outputs = ports.inputs, ports.outputs
        self.history = PeopleHistory(dc.history_s)
        self.radar: RadarTargets | None = None
        self.scan: LaserScan | None = None
        self.pose: RobotPose | None = None  # the robot's, from its localisation; else the configured map_pose
        self._last_frame_ns: int | None = None  # the capture stamp of the last frame looked at (max_rate_hz)
        self.skipped = 0
        rgb = self.pipeline.rgb if isinstance(self.pipeline, ImagePeople) else None
        if rgb is not None and isinstance(rgb.impl, OnnxDetector):  # which execution provider runs, and why
            self.info["provider"] = rgb.impl.provider
            self.flag("provider-fallback", bool(rgb.impl.provider_note))
            if rgb.impl.provider_note:
                self.info["provider_note"] = rgb.impl.provider_note
                logger.warning("detect: %s", rgb.impl.provider_note)

    def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
        if isinstance(body, RobotPose):
            self.pose = body
            return []
        if isinstance(self.pipeline, RadarPeople):  # its one input: radar/targets
            assert isinstance(body, RadarTargets)
            return self._publish(self.pipeline.people(body, header.stamp_ns), header, ctx)
        if isinstance(body, RadarTargets):
            self.radar = body
            return []
        if isinstance(body, LaserScan):
            self.scan = body
            return []
        assert isinstance(body, FusedFrame)
        if self._too_soon(header.stamp_ns):
            return []
        stale = (["thermal"] if body.thermal_c is None else []) + [s for s in OPTIONAL_SOURCES if s in ctx.stale]
        self.flag("thermal-stale", body.thermal_c is None)
        people = self.pipeline.people(body, header.stamp_ns, None if "radar" in stale else self.radar, stale,
                                      None if "laser" in stale else self.scan)
        return self._publish(people, header, ctx)

    def _too_soon(self, stamp_ns: int) -> bool:
        """With ``max_rate_hz``, a frame captured sooner than a period after the last one looked at
        is skipped (counted): the tracker follows on the frames' own stamps."""
        rate = self.dc.max_rate_hz
        if rate is None or self._last_frame_ns is None or stamp_ns - self._last_frame_ns >= 1e9 / rate - 1e6:
            self._last_frame_ns = stamp_ns
            return False
        self.skipped += 1
        self.info["rate_skipped"] = self.skipped
        return True

    def _publish(self, people: People, header: Header, ctx: Context) -> list[Emit]:
        t = self.pipeline.times
        ctx.observe("detect", t.detect_s)
        ctx.observe("attributes", t.attributes_s)
        ctx.observe("track", t.track_s)
        latency_s = (time.time_ns() - header.stamp_ns) / 1e9
        if 0.0 <= latency_s < MAX_LATENCY_S:  # a frame in flight across a clock step is not a latency
            ctx.observe("capture_to_people", latency_s)
        self.info["people"] = len(people.people)
        out = Emit(keys.PEOPLE, people, header.stamp_ns, header.frame_id, header.stages)
        self.history.add(out)
        return [out, Emit(keys.OBSTACLES, obstacles(people, self.dc, self.pose), header.stamp_ns)]

    def queries(self) -> Mapping[str, Answer]:
        def latest(_params: str) -> list[Emit]:
            item = self.history.latest()
            return [item if item is not None else Emit(keys.PEOPLE, People(people=[]), time.time_ns())]

        def window(params: str) -> list[Emit]:
            return self.history.window(*parse_window(params))

        return {keys.Q_PEOPLE: latest, keys.Q_PEOPLE_HISTORY: window}


def obstacles(people: People, dc: DetectWorker, live: RobotPose | None = None) -> Obstacles:
    """People as circular virtual obstacles (camera-laser-fusion-amr-fleet.txt): in the fleet's map
    frame when the robot's pose is known (``live``, from its localisation, else the configured
    ``map_pose``), else in the base frame."""
    pose = live or dc.map_pose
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
    return Obstacles(frame="map" if pose else "base", obstacles=out,
                     robot_pose=(pose.x_m, pose.y_m, pose.yaw_rad) if pose else None)


@worker("detect")
def build(cfg: FusewatchConfig) -> Step:
    dc = cfg.workers.detect
    mount = cfg.workers.radar.mount
    return DetectStep(dc, dc.frames_of(cfg), cfg.workers.fusion.thermal, cfg.workers.radar.radar,
                      (mount.x_m, mount.y_m), cfg.ros2.pose_input())
