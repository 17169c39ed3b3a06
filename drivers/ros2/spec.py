"""The fields that name a sensor's ROS topics and say how to read them: a ``ros2`` sensor's
(live topics) and a ``replay``'s of a rosbag2 recording (recorded topics) are the same."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from pydantic import Field

from schemas.messages import Intrinsics
from service.config.base import ConfigModel

if TYPE_CHECKING:
    from service.ros2.frames import TopicSet

ROS_NAME = r"^/?[A-Za-z_][A-Za-z0-9_/]*$"


class RosTopicFields(ConfigModel):
    topic: str | None = Field(None, pattern=ROS_NAME, description="the colour image, thermal image, LaserScan or radar "
                                                                  "PointCloud2 topic")
    compressed: bool = Field(False, description="the colour topic is sensor_msgs/CompressedImage (JPEG or PNG)")
    depth_topic: str | None = Field(None, pattern=ROS_NAME,
                                    description="rgbd: depth aligned to colour, 16UC1 (mm) or 32FC1 (m)")
    camera_info: str | None = Field(None, pattern=ROS_NAME, description="rgbd: the colour camera's CameraInfo")
    intrinsics: Intrinsics | None = Field(None, description="rgbd: the colour camera's, when no camera_info topic")
    celsius_per_count: float = Field(0.01, gt=0, description="thermal 16UC1: °C = counts * this + celsius_offset "
                                                             "(default: centikelvin, a radiometric Lepton's TLinear)")
    celsius_offset: float = -273.15
    max_skew_ms: float = Field(50.0, gt=0, le=1000, description="rgbd: largest colour/depth stamp difference paired")

    def topic_problem(self, sensor: Literal["rgbd", "thermal", "laser", "radar", "tof"] | str) -> str | None:
        if self.topic is None:
            return "topic: the ROS topic is needed"
        if sensor == "rgbd" and self.camera_info is None and self.intrinsics is None:
            return "camera_info: an rgbd topic needs camera_info (a CameraInfo topic) or intrinsics"
        if sensor == "tof":
            return "sensor: a ToF camera has no ROS message fusewatch reads"
        return None

    def topic_set(self, sensor: str) -> TopicSet:
        from service.ros2.frames import TopicSet

        assert self.topic is not None
        return TopicSet(sensor, self.topic, self.compressed, self.depth_topic, self.camera_info, self.intrinsics,
                        self.celsius_per_count, self.celsius_offset, self.max_skew_ms)
