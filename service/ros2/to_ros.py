"""fusewatch messages -> ROS 2 messages (plain functions, no Zenoh): those sent at the camera's
rate (people, markers, point clouds) as CDR bytes from cdr.py, the rest as rosbags' classes.

Frames follow REP 103 as fusewatch's base frame does (x forward, y left, z up), so positions
carry over unchanged; header stamps are the capture time of what they describe."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from schemas import LaserScan, Obstacles, People, RadarTargets, RGBDFrame, ThermalFrame
from service.ros2 import cdr
from service.ros2.types import store

PERSON_HEIGHT_M = 1.7  # the box and cylinder of a person whose height nobody measured
PERSON_DIAMETER_M = 0.5
MARKER_LIFETIME_NS = 500_000_000  # a marker not refreshed in half a second goes (a person lost)


def _t(name: str) -> Any:
    return store().types[name]


def header(stamp_ns: int, frame_id: str) -> Any:
    time = _t("builtin_interfaces/msg/Time")(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    return _t("std_msgs/msg/Header")(stamp=time, frame_id=frame_id)


def stamp_ns_of(hdr: Any) -> int:
    return int(hdr.stamp.sec) * 1_000_000_000 + int(hdr.stamp.nanosec)


def _vector(x: float, y: float, z: float) -> Any:
    return _t("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))


def quaternion(q: Sequence[float]) -> Any:
    return _t("geometry_msgs/msg/Quaternion")(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def _ground(position_m: Sequence[float]) -> tuple[float, float]:
    return float(position_m[0]), float(position_m[1])


def _placed(people: People) -> list[Any]:
    return [p for p in people.people if p.position_m is not None]


def detections(people: People, stamp_ns: int, frame_id: str) -> bytes:
    """One Detection3D a placed person (CDR): the track id, class "person" with its confidence,
    and a person-sized box standing on the ground under their position, facing where they walk."""
    rows = []
    for p in _placed(people):
        x, y = _ground(p.position_m)
        rows.append((str(p.id), float(p.confidence), (x, y, PERSON_HEIGHT_M / 2), cdr.yaw_quaternion(p.heading_rad or 0.0)))
    return cdr.detection3d_array(stamp_ns, frame_id, rows, (PERSON_DIAMETER_M, PERSON_DIAMETER_M, PERSON_HEIGHT_M))


PERSON_COLOUR, ARROW_COLOUR, TEXT_COLOUR = (0.3, 0.9, 0.3, 0.8), (1.0, 0.85, 0.3, 1.0), (1.0, 1.0, 1.0, 1.0)
# visualization_msgs/Marker's type and action constants
ARROW, CUBE, CYLINDER, TEXT_VIEW_FACING, ADD, DELETEALL = 0, 1, 3, 9, 0, 3


def label(p: Any) -> str:
    """What the text over a person says: id, distance, temperature, speed."""
    parts = [f"#{p.id}"]
    if p.distance_m is not None:
        parts.append(f"{p.distance_m:.1f} m")
    if p.temperature_c is not None:
        parts.append(f"{p.temperature_c:.1f} °C")
    if p.speed_mps is not None:
        parts.append(f"{p.speed_mps:.1f} m/s")
    return " ".join(parts)


def markers(people: People, stamp_ns: int, frame_id: str) -> bytes:
    """For RViz and Foxglove (CDR): DELETEALL first, then a cylinder a person, an arrow along
    their velocity, and a text with id, distance, °C and speed."""
    upright, life = cdr.yaw_quaternion(0.0), MARKER_LIFETIME_NS
    out = [cdr.Marker("", 0, CUBE, DELETEALL, (0.0, 0.0, 0.0), upright, (0.0, 0.0, 0.0), TEXT_COLOUR, life)]
    for p in _placed(people):
        x, y = _ground(p.position_m)
        out.append(cdr.Marker("people", p.id, CYLINDER, ADD, (x, y, PERSON_HEIGHT_M / 2), upright,
                              (PERSON_DIAMETER_M, PERSON_DIAMETER_M, PERSON_HEIGHT_M), PERSON_COLOUR, life))
        if p.velocity_mps is not None and p.speed_mps:
            yaw = math.atan2(p.velocity_mps[1], p.velocity_mps[0])
            out.append(cdr.Marker("velocity", p.id, ARROW, ADD, (x, y, 1.0), cdr.yaw_quaternion(yaw),
                                  (max(p.speed_mps, 0.05), 0.06, 0.06), ARROW_COLOUR, life))
        out.append(cdr.Marker("labels", p.id, TEXT_VIEW_FACING, ADD, (x, y, PERSON_HEIGHT_M + 0.3), upright,
                              (0.0, 0.0, 0.25), TEXT_COLOUR, life, label(p)))
    return cdr.marker_array(stamp_ns, frame_id, out)


def cloud(points: np.ndarray, names: Sequence[str], stamp_ns: int, frame_id: str) -> bytes:
    """A PointCloud2 (CDR) of float32 columns (``points`` [N, len(names)]), unordered (height 1)."""
    return cdr.point_cloud2(stamp_ns, frame_id, points, names)


def obstacle_cloud(obstacles: Obstacles, stamp_ns: int, frame_id: str, per_circle: int = 16,
                   heights_m: Sequence[float] = (0.2, 1.0)) -> bytes:
    """Points on each person's circle, at a knee's and a chest's height, for Nav2's obstacle and
    voxel layers (whose height filters keep what stands between their limits)."""
    if not obstacles.obstacles:
        return cloud(np.zeros((0, 3), np.float32), "xyz", stamp_ns, frame_id)
    a = np.linspace(0, 2 * np.pi, per_circle, endpoint=False)
    c = np.array([o.center_m for o in obstacles.obstacles], float)
    r = np.array([o.radius_m for o in obstacles.obstacles], float)
    xy = c[:, None, :] + r[:, None, None] * np.stack([np.cos(a), np.sin(a)], -1)[None]
    layers = [np.concatenate([xy.reshape(-1, 2), np.full((xy.shape[0] * per_circle, 1), h)], 1) for h in heights_m]
    return cloud(np.concatenate(layers), "xyz", stamp_ns, frame_id)


RADAR_FIELDS = ("x", "y", "z", "velocity", "snr")


def radar_cloud(targets: RadarTargets, stamp_ns: int, base_frame: str, radar_frame: str) -> bytes:
    """Targets with x, y, z, velocity (radial, m/s) and snr (dB): in the base frame when the radar
    is calibrated (every target has its base position), else in the radar's own frame."""
    calibrated = all(t.base_xyz_m is not None for t in targets.targets)
    rows = [[*(t.base_xyz_m if calibrated and t.base_xyz_m is not None else t.xyz_m), t.radial_velocity_mps, t.snr_db]
            for t in targets.targets]
    pts = np.array(rows, np.float32).reshape(-1, len(RADAR_FIELDS))
    return cloud(pts, RADAR_FIELDS, stamp_ns, base_frame if calibrated else radar_frame)


def laser_scan(scan: LaserScan, stamp_ns: int, frame_id: str, period_s: float = 0.0) -> Any:
    """The scan as sensor_msgs/LaserScan (no return: +inf, as REP 117 says)."""
    ranges = np.where(np.isfinite(scan.ranges_m), scan.ranges_m, np.inf).astype(np.float32)
    n = ranges.shape[0]
    return _t("sensor_msgs/msg/LaserScan")(
        header=header(stamp_ns, frame_id), angle_min=float(scan.angle_min_rad),
        angle_max=float(scan.angle_min_rad + scan.angle_increment_rad * max(n - 1, 0)),
        angle_increment=float(scan.angle_increment_rad), time_increment=float(period_s / n if n else 0.0),
        scan_time=float(period_s), range_min=float(scan.range_min_m), range_max=float(scan.range_max_m),
        ranges=ranges, intensities=np.zeros(0, np.float32))


def compressed_image(jpeg: bytes, stamp_ns: int, frame_id: str) -> Any:
    return _t("sensor_msgs/msg/CompressedImage")(header=header(stamp_ns, frame_id), format="jpeg",
                                                 data=np.frombuffer(jpeg, np.uint8))


def image(pixels: np.ndarray, encoding: str, stamp_ns: int, frame_id: str) -> Any:
    """A raw sensor_msgs/Image of a [H, W] or [H, W, C] array (little-endian, rows packed)."""
    a = np.ascontiguousarray(pixels)
    h, w = a.shape[:2]
    return _t("sensor_msgs/msg/Image")(header=header(stamp_ns, frame_id), height=h, width=w, encoding=encoding,
                                       is_bigendian=0, step=a.strides[0], data=a.view(np.uint8).reshape(-1))


def thermal_image(frame: ThermalFrame, stamp_ns: int, frame_id: str) -> Any:
    """The thermal frame in °C as 32FC1."""
    celsius = frame.counts.astype(np.float32) * np.float32(frame.celsius_per_count) + np.float32(frame.celsius_offset)
    return image(celsius.astype("<f4"), "32FC1", stamp_ns, frame_id)


def camera_info(f: RGBDFrame, stamp_ns: int, frame_id: str) -> Any:
    """The colour camera's model (pinhole, no distortion: fusewatch's frames are rectified)."""
    k, (h, w) = f.intrinsics, f.color.shape[:2]
    roi = _t("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return _t("sensor_msgs/msg/CameraInfo")(
        header=header(stamp_ns, frame_id), height=h, width=w, distortion_model="plumb_bob", d=np.zeros(5),
        k=np.array([k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]), r=np.eye(3).reshape(-1),
        p=np.array([k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]), binning_x=0, binning_y=0, roi=roi)


@dataclass(frozen=True)
class Mount:
    """A sensor's frame on the robot: its name, position (m) and orientation (x, y, z, w)."""

    frame: str
    xyz: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]


def tf_static(mounts: Sequence[Mount], stamp_ns: int, parent: str) -> Any:
    ts = _t("geometry_msgs/msg/TransformStamped")
    tr = _t("geometry_msgs/msg/Transform")
    return _t("tf2_msgs/msg/TFMessage")(transforms=[
        ts(header=header(stamp_ns, parent), child_frame_id=m.frame,
           transform=tr(translation=_vector(*m.xyz), rotation=quaternion(m.quaternion))) for m in mounts])
