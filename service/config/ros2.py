"""``[ros2]``: fusewatch as a participant of a ROS 2 graph over rmw_zenoh (no ROS installed).

With it enabled, the supervisor runs the ``ros2`` process: a ROS node that publishes what
fusewatch finds on ROS topics (README, "ROS 2"). Its ``ports`` are what it reads from fusewatch's
own keys, one input per topic switched on.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from pydantic import Field, model_validator

from schemas import FusedFrame, LaserScan, Obstacles, People, RadarTargets, RobotPose, ThermalFrame
from service import keys
from service.config.base import ConfigModel
from service.config.workers import WorkerSection
from service.runtime.step import Input, Output, Ports

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

ROS_ROUTER = "tcp/127.0.0.1:7447"  # where rmw_zenohd listens (its DEFAULT_RMW_ZENOH_ROUTER_CONFIG)
NAME = r"^/?[A-Za-z_][A-Za-z0-9_/]*$"  # a ROS name: letters, digits, underscores, slashes


class Ros2Topic(ConfigModel):
    """One ROS topic: its name (relative to the namespace unless it starts with ``/``), how often
    at most (``rate_hz``; none: every message) and its QoS."""

    name: str = Field(pattern=NAME)
    enabled: bool = True
    rate_hz: float | None = Field(None, gt=0, le=1000)
    reliability: Literal["reliable", "best_effort"] = "reliable"
    depth: int = Field(10, ge=1, le=1000, description="KEEP_LAST depth announced in the QoS")


class Ros2Topics(ConfigModel):
    """What the ROS 2 process publishes. The images are off by default: a camera's every frame
    crosses to the process to be rate-limited there, which costs on a small computer."""

    people: Ros2Topic = Field(default_factory=lambda: Ros2Topic(name="people"))
    # for a viewer (RViz, Foxglove): ten a second look smooth
    markers: Ros2Topic = Field(default_factory=lambda: Ros2Topic(name="people/markers", rate_hz=10.0))
    obstacles: Ros2Topic = Field(default_factory=lambda: Ros2Topic(name="obstacles"))
    radar: Ros2Topic = Field(default_factory=lambda: Ros2Topic(name="radar/targets"))
    scan: Ros2Topic = Field(default_factory=lambda: Ros2Topic(name="scan", reliability="best_effort", depth=5))
    image: Ros2Topic = Field(default_factory=lambda: Ros2Topic(
        name="fused/image/compressed", enabled=False, rate_hz=5.0, reliability="best_effort", depth=1))
    thermal: Ros2Topic = Field(default_factory=lambda: Ros2Topic(
        name="thermal/image", enabled=False, rate_hz=5.0, reliability="best_effort", depth=1))
    # no transient-local durability (docs/ROS2.md): the mounts are sent again each second instead
    tf_static: Ros2Topic = Field(default_factory=lambda: Ros2Topic(name="/tf_static", rate_hz=1.0, depth=1))

    @model_validator(mode="before")
    @classmethod
    def over_the_defaults(cls, data: object) -> object:
        """A topic's table changes what it names, the rest stays the topic's default
        (``[ros2.topics.markers] rate_hz = 30`` keeps its name and QoS)."""
        if not isinstance(data, dict):
            return data
        out = dict(data)
        for name, given in data.items():
            field = cls.model_fields.get(name)
            if isinstance(given, dict) and field is not None and field.default_factory is not None:
                default = field.default_factory()  # type: ignore[call-arg]
                out[name] = {**default.model_dump(), **given}
        return out


class Ros2Settings(WorkerSection):
    enabled: bool = False
    domain_id: int = Field(0, ge=0, le=232, description="ROS_DOMAIN_ID")
    namespace: str | None = Field(None, pattern=NAME, description="the node's namespace (default /<robot>)")
    node: str = Field("fusewatch", pattern=r"^[A-Za-z_][A-Za-z0-9_]*$", description="the ROS node's name")
    base_frame: str = "base_link"
    map_frame: str = "map"
    router: list[str] = Field(default_factory=lambda: [ROS_ROUTER],
                              description="the ROS graph's Zenoh router (rmw_zenohd) the ROS 2 processes join")
    topics: Ros2Topics = Field(default_factory=Ros2Topics)
    pose: str | None = Field(None, pattern=r"^(tf|/?[A-Za-z_][A-Za-z0-9_/]*)$",
                             description="where the robot is in the map: a PoseWithCovarianceStamped topic (e.g. "
                                         "/amcl_pose), or tf (map_frame -> base_frame through /tf)")

    @model_validator(mode="after")
    def _relative_namespace(self) -> Ros2Settings:
        if self.namespace is not None and not self.namespace.startswith("/"):
            self.namespace = "/" + self.namespace
        return self

    def pose_input(self) -> Input | None:
        """What a worker reads for the robot's pose, when this process publishes it."""
        return Input(keys.POSE, (RobotPose,), depth=2, optional=True, field="pose") if self.enabled and self.pose else None

    def namespace_of(self, robot: str) -> str:
        return self.namespace or f"/{robot}"

    def ports(self, cfg: FusewatchConfig) -> Ports:
        t = self.topics
        inputs: list[Input] = []
        if t.people.enabled or t.markers.enabled:
            inputs.append(Input(keys.PEOPLE, (People,), depth=4, field="topics.people"))
        if t.obstacles.enabled:
            inputs.append(Input(keys.OBSTACLES, (Obstacles,), depth=4, optional=True, field="topics.obstacles"))
        if t.radar.enabled:
            inputs.append(Input(keys.RADAR_TARGETS, (RadarTargets,), depth=4, optional=True, field="topics.radar"))
        own = [s for s in cfg.sensors if s.enabled and s.kind != "ros2"]
        if t.scan.enabled:
            inputs += [Input(s.key, (LaserScan,), depth=2, optional=True, field="topics.scan")
                       for s in own if s.sensor_class == "laser"]
        if t.image.enabled:
            inputs.append(Input(keys.fused(cfg.workers.detect.frames_of(cfg)), (FusedFrame,), depth=1, optional=True,
                                field="topics.image"))
        if t.thermal.enabled:
            inputs += [Input(s.key, (ThermalFrame,), depth=1, optional=True, field="topics.thermal")
                       for s in own if s.sensor_class == "thermal"]
        return Ports(tuple(inputs), (Output(keys.POSE, RobotPose),) if self.pose else ())
