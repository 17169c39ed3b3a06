"""Which ROS messages a fusewatch message becomes, and on which topic: what the ROS 2 process
publishes live and what a rosbag2 export writes are the same table.

A ROS message is built and serialised only when asked (``Translated.encode``): the live process
skips topics nobody subscribes to or that are over their rate."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from schemas import FusedFrame, LaserScan, Message, Obstacles, People, RadarTargets, RGBDFrame, ThermalFrame
from service.config import FusewatchConfig
from service.config.ros2 import Ros2Topic
from service.ros2 import to_ros, types, wire

# a recording's raw camera frames, as a camera driver names them (realsense2_camera's layout)
CAMERA_TOPICS = {"color": "color/image_raw", "depth": "aligned_depth_to_color/image_raw", "camera_info": "color/camera_info"}


@dataclass(frozen=True)
class Translated:
    """One ROS message a fusewatch message becomes: its topic's field of ``[ros2.topics]`` (or a
    camera's raw topic), the sensor it is of (per-sensor topics), its type and how to make its CDR."""

    field: str
    sensor: str
    msgtype: str
    encode: Callable[[], bytes]


def _serialised(field: str, sensor: str, msgtype: str, build: Callable[[], Any]) -> Translated:
    """A message built as rosbags' object and serialised by it (the types not written by cdr.py)."""
    return Translated(field, sensor, msgtype, lambda: types.cdr(build(), msgtype))


class Translator:
    """The table for one configuration: topic names, frames, the newest people (drawn on images)."""

    def __init__(self, cfg: FusewatchConfig, robot: str | None = None) -> None:
        self.cfg, self.settings = cfg, cfg.ros2
        self.namespace = self.settings.namespace_of(robot or cfg.robot)
        self.people: People | None = None

    def topic(self, field: str, sensor: str = "") -> str:
        """The topic's full name: ``[ros2.topics]``'s, under ``<sensor>/`` where a class has several."""
        if field in CAMERA_TOPICS:
            return wire.qualified(self.namespace, f"{sensor}/{CAMERA_TOPICS[field]}")
        name = self.setting(field).name
        if sensor and self.several(sensor):
            name = f"{sensor}/{name}"
        return wire.qualified(self.namespace, name)

    def setting(self, field: str) -> Ros2Topic:
        found: Ros2Topic = getattr(self.settings.topics, field)
        return found

    def several(self, sensor: str) -> bool:
        spec = self.cfg.sensor(sensor)
        cls = spec.sensor_class if spec is not None else ""
        return sum(1 for s in self.cfg.sensors if s.enabled and s.sensor_class == cls) > 1

    def messages(self, key: str, body: Message, stamp: int, frame_id: str = "") -> list[Translated]:
        s = self.settings
        sensor = key.rsplit("/", 1)[-1] if key.startswith(("raw/", "fused/")) else ""
        if isinstance(body, People):
            self.people = body
            return [Translated("people", "", types.DETECTIONS, lambda: to_ros.detections(body, stamp, s.base_frame)),
                    Translated("markers", "", types.MARKERS, lambda: to_ros.markers(body, stamp, s.base_frame))]
        if isinstance(body, Obstacles):
            frame = s.map_frame if body.frame == "map" else s.base_frame
            return [Translated("obstacles", "", types.POINTS, lambda: to_ros.obstacle_cloud(body, stamp, frame))]
        if isinstance(body, RadarTargets):
            radar = self.cfg.workers.radar.radar
            return [Translated("radar", "", types.POINTS, lambda: to_ros.radar_cloud(body, stamp, s.base_frame, radar))]
        if isinstance(body, LaserScan):
            return [_serialised("scan", sensor, types.SCAN, lambda: to_ros.laser_scan(body, stamp, sensor))]
        if isinstance(body, ThermalFrame):
            camera = self.cfg.workers.fusion.rgbd  # registered onto it: given in its frame
            return [_serialised("thermal", sensor, types.IMAGE, lambda: to_ros.thermal_image(body, stamp, camera))]
        if isinstance(body, FusedFrame):
            return [_serialised("image", "", types.COMPRESSED, lambda: self._image(body, stamp, sensor))]
        if isinstance(body, RGBDFrame):
            return self._camera(body, stamp, sensor)
        return []

    def _image(self, f: FusedFrame, stamp: int, sensor: str) -> Any:
        from service.dash.state import render_fused

        return to_ros.compressed_image(render_fused(f, self.people) or b"", stamp, sensor)

    def _camera(self, f: RGBDFrame, stamp: int, sensor: str) -> list[Translated]:
        # the camera model first, as camera drivers send it: a reader has it for the image after it
        out = [_serialised("camera_info", sensor, types.CAMERA_INFO, lambda: to_ros.camera_info(f, stamp, sensor)),
               _serialised("color", sensor, types.IMAGE, lambda: to_ros.image(f.color, "bgr8", stamp, sensor))]
        if f.depth is not None:
            out.append(_serialised("depth", sensor, types.IMAGE, lambda: to_ros.image(depth_mm(f), "16UC1", stamp, sensor)))
        return out


def depth_mm(f: RGBDFrame) -> np.ndarray:
    """An RGB-D frame's depth as 16UC1 mm (a Kinect's raw values through its model), 0 = no reading."""
    if f.depth_encoding == "mm" and f.depth is not None:
        return f.depth.astype("<u2", copy=False)
    depth = f.depth_m()
    assert depth is not None
    return np.where(np.isfinite(depth), np.rint(depth * 1000.0), 0).astype("<u2")
