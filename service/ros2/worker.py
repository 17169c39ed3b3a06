"""The ROS 2 process: a ROS node on rmw_zenoh's keys that publishes what fusewatch finds.

people -> vision_msgs/Detection3DArray and a MarkerArray; obstacles -> a PointCloud2 (map frame
when the robot's pose is known); radar targets -> a PointCloud2 with velocity and SNR; the laser
scans of fusewatch's own drivers -> LaserScan; the fused image -> CompressedImage and thermal ->
32FC1 Image (both off by default, rate-limited); the sensors' mounts -> /tf_static each second.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from schemas import FusedFrame, Header, LaserScan, Message, Obstacles, People, RadarTargets, ThermalFrame
from service.config import FusewatchConfig
from service.config.kinds import worker
from service.config.ros2 import Ros2Topic
from service.ros2 import to_ros, types
from service.ros2.mounts import sensor_mounts
from service.ros2.publishers import RosNode, RosPublisher
from service.runtime.step import Context, Emit, Foreign, Step


class Ros2Step(Step):
    def __init__(self, cfg: FusewatchConfig) -> None:
        super().__init__()
        self.cfg, self.settings = cfg, cfg.ros2
        ports = self.settings.ports(cfg)
        self.inputs, self.outputs = ports.inputs, ports.outputs
        self.rate_hz = self.settings.topics.tf_static.rate_hz if self.settings.topics.tf_static.enabled else None
        self.mounts = sensor_mounts(cfg)
        self.joins = self.settings.router
        self.pubs: dict[str, RosPublisher] = {}
        self.scans: dict[str, RosPublisher] = {}
        self.thermals: dict[str, RosPublisher] = {}
        self.people: People | None = None  # the newest, drawn on the fused image

    def join(self, session_id: str) -> Foreign:
        s, t = self.settings, self.settings.topics
        node = RosNode(s.domain_id, session_id, s.namespace_of(self.cfg.robot), s.node)
        wanted = {"people": types.DETECTIONS, "markers": types.MARKERS, "obstacles": types.POINTS, "radar": types.POINTS,
                  "image": types.COMPRESSED, "tf_static": types.TF}
        for name, msgtype in wanted.items():
            topic = getattr(t, name)
            if topic.enabled:
                self.pubs[name] = node.publisher(topic, msgtype)
        self.scans = self._per_sensor(node, "laser", t.scan, types.SCAN) if t.scan.enabled else {}
        self.thermals = self._per_sensor(node, "thermal", t.thermal, types.IMAGE) if t.thermal.enabled else {}
        keys = tuple(p.key for p in [*self.pubs.values(), *self.scans.values(), *self.thermals.values()])
        return Foreign(publishes=keys, tokens=node.tokens())

    def _per_sensor(self, node: RosNode, sensor_class: str, topic: Ros2Topic, msgtype: str) -> dict[str, RosPublisher]:
        """One topic per sensor of a class: the configured name for one, ``<sensor>/<name>`` for several."""
        keys = [i.key for i in self.inputs if i.key.startswith(f"raw/{sensor_class}/")]
        return {k: node.publisher(topic, msgtype, topic.name if len(keys) == 1 else f"{k.rsplit('/', 1)[-1]}/{topic.name}")
                for k in keys}

    def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
        frames, stamp = self.settings, header.stamp_ns
        if isinstance(body, People):
            self.people = body
            self._send("people", lambda: to_ros.detections(body, stamp, frames.base_frame), ctx)
            self._send("markers", lambda: to_ros.markers(body, stamp, frames.base_frame), ctx)
        elif isinstance(body, Obstacles):
            frame = frames.map_frame if body.frame == "map" else frames.base_frame
            self._send("obstacles", lambda: to_ros.obstacle_cloud(body, stamp, frame), ctx)
        elif isinstance(body, RadarTargets):
            radar = self.cfg.workers.radar.radar
            self._send("radar", lambda: to_ros.radar_cloud(body, stamp, frames.base_frame, radar), ctx)
        elif isinstance(body, LaserScan):
            self._send_to(self.scans.get(key), lambda: to_ros.laser_scan(body, stamp, key.rsplit("/", 1)[-1]), ctx)
        elif isinstance(body, FusedFrame):
            self._send("image", lambda: self._image(body, stamp, key), ctx)
        elif isinstance(body, ThermalFrame):
            self._send_to(self.thermals.get(key),
                          lambda: to_ros.thermal_image(body, stamp, self.cfg.workers.fusion.rgbd), ctx)
        return []

    def _image(self, f: FusedFrame, stamp: int, key: str) -> Any:
        from service.dash.state import render_fused

        return to_ros.compressed_image(render_fused(f, self.people) or b"", stamp, key.rsplit("/", 1)[-1])

    def _send(self, name: str, build: Callable[[], Any], ctx: Context) -> None:
        self._send_to(self.pubs.get(name), build, ctx)

    def _send_to(self, pub: RosPublisher | None, build: Callable[[], Any], ctx: Context) -> None:
        # nothing built for a topic switched off, over its rate, or that no ROS node subscribes to
        if pub is None or not pub.due(ctx.now_ns) or not ctx.wanted(pub.key):
            return
        t0 = time.perf_counter()
        self.send(pub.sample(build(), ctx.now_ns))
        ctx.observe(f"ros2.{pub.endpoint.topic}", time.perf_counter() - t0)

    def on_tick(self, tick: int, ctx: Context) -> list[Emit]:
        if self.mounts:
            mounts, parent = self.mounts, self.settings.base_frame
            self._send("tf_static", lambda: to_ros.tf_static(mounts, ctx.now_ns, parent), ctx)
        return []


@worker("ros2")
def build(cfg: FusewatchConfig) -> Step:
    return Ros2Step(cfg)
