"""The ROS 2 process: a ROS node on rmw_zenoh's keys that publishes what fusewatch finds.

people -> vision_msgs/Detection3DArray and a MarkerArray; obstacles -> a PointCloud2 (map frame
when the robot's pose is known); radar targets -> a PointCloud2 with velocity and SNR; the laser
scans of fusewatch's own drivers -> LaserScan; the fused image -> CompressedImage and thermal ->
32FC1 Image (both off by default, rate-limited); the sensors' mounts -> /tf_static each second.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from schemas import Header, Message, RobotPose
from service import keys
from service.config import FusewatchConfig
from service.config.kinds import worker
from service.ros2 import to_ros, types, wire
from service.ros2.mounts import sensor_mounts
from service.ros2.pose import TfTree, from_pose
from service.ros2.publishers import RosNode, RosPublisher, RosSubscriptions
from service.ros2.translate import Translator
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
        self.translator = Translator(cfg)
        self.pubs: dict[tuple[str, str], RosPublisher] = {}  # (field of [ros2.topics], sensor) -> its publisher
        self.subs: RosSubscriptions | None = None
        self.tf = TfTree()

    def join(self, session_id: str) -> Foreign:
        s = self.settings
        node = RosNode(s.domain_id, session_id, s.namespace_of(self.cfg.robot), s.node)
        for field, msgtype, sensors in self._topics():
            topic = self.translator.setting(field)
            if topic.enabled:
                for sensor in sensors:
                    self.pubs[field, sensor] = node.publisher(topic, msgtype, self.translator.topic(field, sensor))
        self.subs = RosSubscriptions(node)
        listens: tuple[str, ...] = ()
        if s.pose == "tf":
            listens = (self.subs.add("tf", "/tf", types.TF, wire.Qos("reliable", 100)),)
        elif s.pose:
            listens = (self.subs.add("pose", s.pose, types.POSE, wire.Qos("reliable", 1)),)
        return Foreign(publishes=tuple(p.key for p in self.pubs.values()), subscribes=listens, tokens=node.tokens(),
                       depth=100 if s.pose == "tf" else 2)  # /tf: every transform counts, not only the newest

    def _topics(self) -> list[tuple[str, str, list[str]]]:
        """(field, ROS type, the sensors it has a topic for) of everything it may publish."""
        def of(cls: str) -> list[str]:
            return [i.key.rsplit("/", 1)[-1] for i in self.inputs if i.key.startswith(f"raw/{cls}/")]

        return [("people", types.DETECTIONS, [""]), ("markers", types.MARKERS, [""]), ("obstacles", types.POINTS, [""]),
                ("radar", types.POINTS, [""]), ("image", types.COMPRESSED, [""]), ("tf_static", types.TF, [""]),
                ("scan", types.SCAN, of("laser")), ("thermal", types.IMAGE, of("thermal"))]

    def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
        for t in self.translator.messages(key, body, header.stamp_ns, header.frame_id):
            self._send(self.pubs.get((t.field, t.sensor)), t.encode, ctx)
        return []

    def _send(self, pub: RosPublisher | None, encode: Callable[[], bytes], ctx: Context) -> None:
        # nothing built for a topic switched off, over its rate, or that no ROS node subscribes to
        if pub is None or not pub.due(ctx.now_ns) or not ctx.wanted(pub.key):
            return
        t0 = time.perf_counter()
        self.send(pub.sample(encode(), ctx.now_ns))
        ctx.observe(f"ros2.{pub.endpoint.topic}", time.perf_counter() - t0)

    def on_sample(self, key: str, payload: bytes, attachment: bytes | None, ctx: Context) -> list[Emit]:
        """The robot's pose, from its localisation: on ``pose`` for the detect worker."""
        assert self.subs is not None
        role, msg = self.subs.decode(key, payload, attachment)
        s = self.settings
        if role == "pose":
            return [Emit(keys.POSE, from_pose(msg, s.map_frame), to_ros.stamp_ns_of(msg.header), s.map_frame)]
        self.tf.take(msg)
        found = self.tf.lookup(s.map_frame, s.base_frame)
        self.flag("no-pose", found is None)
        if found is None or not msg.transforms:
            return []
        x, y, yaw = found
        stamp = max(to_ros.stamp_ns_of(t.header) for t in msg.transforms)
        return [Emit(keys.POSE, RobotPose(frame=s.map_frame, x_m=x, y_m=y, yaw_rad=yaw), stamp, s.map_frame)]

    def on_tick(self, tick: int, ctx: Context) -> list[Emit]:
        if self.mounts:
            mounts, parent = self.mounts, self.settings.base_frame
            self._send(self.pubs.get(("tf_static", "")),
                       lambda: types.cdr(to_ros.tf_static(mounts, ctx.now_ns, parent), types.TF), ctx)
        return []


@worker("ros2")
def build(cfg: FusewatchConfig) -> Step:
    return Ros2Step(cfg)
