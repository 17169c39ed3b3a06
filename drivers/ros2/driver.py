"""A ROS 2 topic in place of a driver: a robot's realsense2_camera, Lepton node, sick_scan_xd or
rplidar_ros feeds fusewatch with no driver of ours, over rmw_zenoh (no ROS installed).

The process declares a ROS node (``<[ros2] node>_<sensor>``) with a subscription token per topic,
so ``ros2 topic info`` counts it. It subscribes to the topic's key under any type hash, so a
publisher of another distro's message is reported (counted in health, a warning naming both
hashes), not silently missed. The newest sample wins; those overwritten are counted as drops.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from pydantic import Field, model_validator

from drivers.ros2.spec import ROS_NAME, RosTopicFields
from schemas import Message, RadarPoints, RGBDFrame, ThermalFrame
from service.config.kinds import SensorSpec, driver
from service.runtime import Context, Emit, Step
from service.runtime.step import Foreign, Output

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig
    from service.ros2.publishers import RosSubscriptions


@driver(sensor=None)
class Ros2Sensor(SensorSpec, RosTopicFields):
    """A sensor whose frames come from a ROS 2 topic ([ros2]'s domain, namespace and router;
    ``topic`` relative to the namespace unless it starts with /)."""

    kind: Literal["ros2"] = "ros2"
    sensor: Literal["rgbd", "thermal", "laser", "radar"] = Field(description="what it publishes as: raw/<sensor>/<name>")
    topic: str = Field(pattern=ROS_NAME, description="the colour image, thermal image, LaserScan or radar PointCloud2 "
                                                     "topic (relative to [ros2] namespace unless it starts with /)")
    reliability: Literal["reliable", "best_effort"] = "best_effort"
    stale_after_s: float = Field(2.0, gt=0, le=60, description="a topic quiet this long is reported in health")

    @model_validator(mode="after")
    def _topics(self) -> Ros2Sensor:
        problem = self.topic_problem(self.sensor)
        if problem:
            raise ValueError(problem)
        return self

    @property
    def sensor_class(self) -> str:
        return self.sensor

    def outputs(self) -> tuple[Output, ...]:
        kinds: dict[str, type[Message]] = {"rgbd": RGBDFrame, "thermal": ThermalFrame, "radar": RadarPoints}
        message = kinds.get(self.sensor)
        return super().outputs() if message is None else (Output(self.key, message),)

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return Ros2SensorStep(self, cfg)


class Ros2SensorStep(Step):
    rate_hz = 2.0  # how often it checks that its topics keep coming

    def __init__(self, spec: Ros2Sensor, cfg: FusewatchConfig) -> None:
        from service.ros2.frames import FrameAssembler

        super().__init__()
        self.spec, self.ros = spec, cfg.ros2
        self.namespace = self.ros.namespace_of(cfg.robot)
        self.outputs = spec.outputs()
        self.joins = self.ros.router
        self.topics = spec.topic_set(spec.sensor)
        self.frames = FrameAssembler(self.topics)
        self.subs: RosSubscriptions | None = None
        self.last_seen: dict[str, float] = {}
        self.started_s: float | None = None

    def join(self, session_id: str) -> Foreign:
        from service.ros2 import wire
        from service.ros2.publishers import RosNode, RosSubscriptions

        node = RosNode(self.ros.domain_id, session_id, self.namespace, f"{self.ros.node}_{self.spec.name}")
        self.subs = RosSubscriptions(node)
        exprs = [self.subs.add(role, topic, msgtype, wire.Qos(self.spec.reliability, 2))
                 for role, topic, msgtype in self.topics.topics()]
        return Foreign(subscribes=tuple(exprs), tokens=node.tokens(), depth=2)

    def on_sample(self, key: str, payload: bytes, attachment: bytes | None, ctx: Context) -> list[Emit]:
        assert self.subs is not None
        role, msg = self.subs.decode(key, payload, attachment)
        self.last_seen[role] = ctx.now_ns / 1e9
        out = [Emit(self.spec.key, f.body, f.stamp_ns, f.frame_id) for f in self.frames.take(role, msg)]
        self.flag("no-camera-info", self.spec.sensor == "rgbd" and self.frames.intrinsics is None)
        return out

    def on_tick(self, tick: int, ctx: Context) -> list[Emit]:
        now = ctx.now_ns / 1e9
        self.started_s = self.started_s if self.started_s is not None else now
        quiet = [role for role, _, _ in self.topics.topics()
                 if now - self.last_seen.get(role, self.started_s) > self.spec.stale_after_s]
        self.flag("topic-quiet", bool(quiet))
        self.info["quiet"] = ", ".join(quiet)
        return []
