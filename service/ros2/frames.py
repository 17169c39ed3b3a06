"""A sensor's ROS messages made into fusewatch frames, whether they arrive live (a ``ros2``
sensor) or from a rosbag2 recording (a ``replay``): colour paired with the depth nearest it in
time and the camera model of CameraInfo, thermal images with their radiometric model, scans,
radar point clouds."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from schemas import Message, RGBDFrame, ThermalFrame
from schemas.messages import Intrinsics
from service.ros2 import from_ros, types
from service.ros2.to_ros import stamp_ns_of

MAIN, DEPTH, INFO = "main", "depth", "info"


@dataclass(frozen=True)
class Frame:
    body: Message
    stamp_ns: int
    frame_id: str


@dataclass(frozen=True)
class TopicSet:
    """Which topics make one sensor, and how to read them (a sensor spec's fields)."""

    sensor: str  # rgbd, thermal, laser or radar
    topic: str
    compressed: bool = False
    depth_topic: str | None = None
    camera_info: str | None = None
    intrinsics: Intrinsics | None = None
    celsius_per_count: float = 0.01
    celsius_offset: float = -273.15
    max_skew_ms: float = 50.0

    def topics(self) -> list[tuple[str, str, str]]:
        """(role, topic, ROS type) of each topic read."""
        main = {"rgbd": types.COMPRESSED if self.compressed else types.IMAGE, "thermal": types.IMAGE,
                "laser": types.SCAN, "radar": types.POINTS}[self.sensor]
        found = [(MAIN, self.topic, main)]
        if self.sensor == "rgbd" and self.depth_topic:
            found.append((DEPTH, self.depth_topic, types.IMAGE))
        if self.sensor == "rgbd" and self.camera_info:
            found.append((INFO, self.camera_info, types.CAMERA_INFO))
        return found


class FrameAssembler:
    """``take`` each decoded message of a role; it returns the frames complete with it."""

    def __init__(self, topics: TopicSet) -> None:
        self.t = topics
        self.intrinsics = topics.intrinsics
        self.colour: tuple[int, np.ndarray] | None = None  # (stamp, BGR) waiting for its depth
        self.depth: tuple[int, np.ndarray] | None = None

    def take(self, role: str, msg: Any) -> list[Frame]:
        t, stamp, frame = self.t, stamp_ns_of(msg.header), str(msg.header.frame_id)
        if role == INFO:  # the frames waiting for it may go now
            self.intrinsics = from_ros.intrinsics(msg)
            return self._rgbd(frame)
        if t.sensor == "laser":
            return [Frame(from_ros.laser(msg), stamp, frame)]
        if t.sensor == "radar":
            return [Frame(from_ros.radar_points(msg), stamp, frame)]
        if t.sensor == "thermal":
            counts, per, offset = from_ros.thermal_counts(msg, t.celsius_per_count, t.celsius_offset)
            return [Frame(ThermalFrame(counts=counts, celsius_per_count=per, celsius_offset=offset), stamp, frame)]
        if role == DEPTH:
            self.depth = (stamp, from_ros.depth_mm(msg))
        else:
            self.colour = (stamp, from_ros.bgr(msg))
        return self._rgbd(frame)

    def _rgbd(self, frame: str) -> list[Frame]:
        """A colour frame and the depth nearest it in time, once both are in (colour alone when
        there is no depth topic) and the camera model is known."""
        if self.colour is None or self.intrinsics is None:
            return []
        depth = None
        if self.t.depth_topic:
            if self.depth is None or abs(self.depth[0] - self.colour[0]) > self.t.max_skew_ms * 1e6:
                return []
            depth = self.depth[1]
        stamp, colour = self.colour
        self.colour = self.depth = None
        return [Frame(RGBDFrame(color=colour, depth=depth, intrinsics=self.intrinsics), stamp, frame)]
