"""A ROS 2 topic in place of a driver: a robot's realsense2_camera, Lepton node, sick_scan_xd or
rplidar_ros feeds fusewatch with no driver of ours, over rmw_zenoh (no ROS installed).

The process declares a ROS node (``<[ros2] node>_<sensor>``) with a subscription token per topic,
so ``ros2 topic info`` counts it. It subscribes to the topic's key under any type hash, so a
publisher of another distro's message is reported (counted in health, a warning naming both
hashes), not silently missed. The newest sample wins; those overwritten are counted as drops.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, model_validator

from schemas import Message, RadarPoints, RGBDFrame, ThermalFrame
from schemas.messages import Intrinsics
from service.config.kinds import SensorSpec, driver
from service.runtime import Context, Emit, Step
from service.runtime.step import Foreign, Output

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

ROS_NAME = r"^/?[A-Za-z_][A-Za-z0-9_/]*$"


@driver(sensor=None)
class Ros2Sensor(SensorSpec):
    """A sensor whose frames come from a ROS 2 topic ([ros2]'s domain, namespace and router)."""

    kind: Literal["ros2"] = "ros2"
    sensor: Literal["rgbd", "thermal", "laser", "radar"] = Field(description="what it publishes as: raw/<sensor>/<name>")
    topic: str = Field(pattern=ROS_NAME, description="the colour image, thermal image, LaserScan or radar PointCloud2 "
                                                     "(relative to [ros2] namespace unless it starts with /)")
    compressed: bool = Field(False, description="the colour topic is sensor_msgs/CompressedImage (JPEG or PNG)")
    depth_topic: str | None = Field(None, pattern=ROS_NAME,
                                    description="rgbd: depth aligned to colour, 16UC1 (mm) or 32FC1 (m)")
    camera_info: str | None = Field(None, pattern=ROS_NAME, description="rgbd: the colour camera's CameraInfo")
    intrinsics: Intrinsics | None = Field(None, description="rgbd: the colour camera's, when no camera_info topic")
    celsius_per_count: float = Field(0.01, gt=0, description="thermal 16UC1: °C = counts * this + celsius_offset "
                                                             "(default: centikelvin, a radiometric Lepton's TLinear)")
    celsius_offset: float = -273.15
    max_skew_ms: float = Field(50.0, gt=0, le=1000, description="rgbd: largest colour/depth stamp difference paired")
    reliability: Literal["reliable", "best_effort"] = "best_effort"
    stale_after_s: float = Field(2.0, gt=0, le=60, description="a topic quiet this long is reported in health")

    @model_validator(mode="after")
    def _camera_model(self) -> Ros2Sensor:
        if self.sensor == "rgbd" and self.camera_info is None and self.intrinsics is None:
            raise ValueError("an rgbd ros2 sensor needs camera_info (a CameraInfo topic) or intrinsics")
        return self

    @property
    def sensor_class(self) -> str:
        return self.sensor

    def outputs(self) -> tuple[Output, ...]:
        kinds: dict[str, type[Message]] = {"rgbd": RGBDFrame, "thermal": ThermalFrame, "radar": RadarPoints}
        message = kinds.get(self.sensor)
        return super().outputs() if message is None else (Output(self.key, message),)

    def topics(self) -> list[tuple[str, str, str]]:
        """(role, topic, ROS type) of each topic it reads."""
        from service.ros2 import types

        main = {"rgbd": types.COMPRESSED if self.compressed else types.IMAGE, "thermal": types.IMAGE,
                "laser": types.SCAN, "radar": types.POINTS}[self.sensor]
        found = [("main", self.topic, main)]
        if self.sensor == "rgbd" and self.depth_topic:
            found.append(("depth", self.depth_topic, types.IMAGE))
        if self.sensor == "rgbd" and self.camera_info:
            found.append(("info", self.camera_info, types.CAMERA_INFO))
        return found

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return Ros2SensorStep(self, cfg)


class Ros2SensorStep(Step):
    rate_hz = 2.0  # how often it checks that its topics keep coming

    def __init__(self, spec: Ros2Sensor, cfg: FusewatchConfig) -> None:
        super().__init__()
        self.spec, self.ros = spec, cfg.ros2
        self.namespace = self.ros.namespace_of(cfg.robot)
        self.outputs = spec.outputs()
        self.joins = self.ros.router
        self.roles: dict[str, tuple[str, str, str, str]] = {}  # key expression -> role, topic, type, hash
        self.last_seen: dict[str, float] = {}
        self.started_s: float | None = None
        self.intrinsics = spec.intrinsics
        self.colour: tuple[int, Any] | None = None  # (stamp, BGR) waiting for its depth
        self.depth: tuple[int, Any] | None = None

    def join(self, session_id: str) -> Foreign:
        from service.ros2 import wire
        from service.ros2.publishers import RosNode

        node = RosNode(self.ros.domain_id, session_id, self.namespace, f"{self.ros.node}_{self.spec.name}")
        for role, topic, msgtype in self.spec.topics():
            ep = node.endpoint("MS", topic, msgtype, wire.Qos(self.spec.reliability, 2))
            self.roles[ep.key.rsplit("/", 1)[0] + "/*"] = (role, ep.topic, msgtype, ep.type_hash)
        return Foreign(subscribes=tuple(self.roles), tokens=node.tokens(), depth=2)

    def on_sample(self, key: str, payload: bytes, attachment: bytes | None, ctx: Context) -> list[Emit]:
        from service.ros2 import types, wire

        expr, theirs = key.rsplit("/", 1)
        role, topic, msgtype, ours = self.roles[expr + "/*"]
        if theirs != ours:
            raise ValueError(f"topic {topic}: type hash {theirs} is not {msgtype}'s {ours} (another ROS distro's message?)")
        wire.parse_attachment(attachment)
        try:
            msg = types.from_cdr(payload, msgtype)
        except Exception as exc:  # rosbags raises what the bytes make it (struct, index, unicode errors)
            raise ValueError(f"topic {topic}: does not decode as {msgtype}: {type(exc).__name__}: {exc}") from None
        self.last_seen[role] = ctx.now_ns / 1e9
        return self._use(role, msg)

    def _use(self, role: str, msg: Any) -> list[Emit]:
        from service.ros2 import from_ros
        from service.ros2.to_ros import stamp_ns_of

        s, stamp, frame = self.spec, stamp_ns_of(msg.header), msg.header.frame_id
        if role == "info":
            self.intrinsics = from_ros.intrinsics(msg)
            return []
        if s.sensor == "laser":
            return [Emit(s.key, from_ros.laser(msg), stamp, frame)]
        if s.sensor == "radar":
            return [Emit(s.key, from_ros.radar_points(msg), stamp, frame)]
        if s.sensor == "thermal":
            counts, per, offset = from_ros.thermal_counts(msg, s.celsius_per_count, s.celsius_offset)
            return [Emit(s.key, ThermalFrame(counts=counts, celsius_per_count=per, celsius_offset=offset), stamp, frame)]
        if role == "depth":
            self.depth = (stamp, from_ros.depth_mm(msg))
        else:
            self.colour = (stamp, from_ros.bgr(msg))
        return self._rgbd(frame)

    def _rgbd(self, frame: str) -> list[Emit]:
        """A colour frame and the depth nearest it in time, once both are in (colour alone when
        there is no depth topic), and the camera model is known."""
        if self.colour is None or self.intrinsics is None:
            self.flag("no-camera-info", self.intrinsics is None)
            return []
        self.flag("no-camera-info", False)
        depth = None
        if self.spec.depth_topic:
            if self.depth is None or abs(self.depth[0] - self.colour[0]) > self.spec.max_skew_ms * 1e6:
                return []
            depth = self.depth[1]
        stamp, colour = self.colour
        self.colour = self.depth = None
        return [Emit(self.spec.key, RGBDFrame(color=colour, depth=depth, intrinsics=self.intrinsics), stamp, frame)]

    def on_tick(self, tick: int, ctx: Context) -> list[Emit]:
        now = ctx.now_ns / 1e9
        self.started_s = self.started_s if self.started_s is not None else now
        quiet = [role for role, _, _ in self.spec.topics()
                 if now - self.last_seen.get(role, self.started_s) > self.spec.stale_after_s]
        self.flag("topic-quiet", bool(quiet))
        self.info["quiet"] = ", ".join(quiet)
        return []
