"""fusewatch messages -> ROS 2 messages (rosbags' classes; plain functions, no Zenoh).

Frames follow REP 103 as fusewatch's base frame does (x forward, y left, z up), so positions
carry over unchanged; header stamps are the capture time of what they describe."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from schemas import LaserScan, Obstacles, People, RadarTargets, RGBDFrame, ThermalFrame
from service.ros2.types import store

PERSON_HEIGHT_M = 1.7  # the box and cylinder of a person whose height nobody measured
PERSON_DIAMETER_M = 0.5
MARKER_LIFETIME_NS = 500_000_000  # a marker not refreshed in half a second goes (a person lost)
FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32


def _t(name: str) -> Any:
    return store().types[name]


def header(stamp_ns: int, frame_id: str) -> Any:
    time = _t("builtin_interfaces/msg/Time")(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    return _t("std_msgs/msg/Header")(stamp=time, frame_id=frame_id)


def stamp_ns_of(hdr: Any) -> int:
    return int(hdr.stamp.sec) * 1_000_000_000 + int(hdr.stamp.nanosec)


def _point(x: float, y: float, z: float) -> Any:
    return _t("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=float(z))


def _vector(x: float, y: float, z: float) -> Any:
    return _t("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))


def _yaw(yaw: float) -> Any:
    return _t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def quaternion(q: Sequence[float]) -> Any:
    return _t("geometry_msgs/msg/Quaternion")(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> Any:
    return _t("geometry_msgs/msg/Pose")(position=_point(x, y, z), orientation=_yaw(yaw))


def _ground(position_m: Sequence[float]) -> tuple[float, float]:
    return float(position_m[0]), float(position_m[1])


def detections(people: People, stamp_ns: int, frame_id: str) -> Any:
    """One Detection3D a placed person: the track id, class "person" with its confidence, and a
    person-sized box standing on the ground under their position, facing where they walk."""
    hdr = header(stamp_ns, frame_id)
    out = []
    for p in people.people:
        if p.position_m is None:
            continue
        x, y = _ground(p.position_m)
        pose = _pose(x, y, PERSON_HEIGHT_M / 2, p.heading_rad or 0.0)
        cov = np.zeros(36, dtype=np.float64)
        hyp = _t("vision_msgs/msg/ObjectHypothesisWithPose")(
            hypothesis=_t("vision_msgs/msg/ObjectHypothesis")(class_id="person", score=float(p.confidence)),
            pose=_t("geometry_msgs/msg/PoseWithCovariance")(pose=pose, covariance=cov))
        box = _t("vision_msgs/msg/BoundingBox3D")(center=pose, size=_vector(PERSON_DIAMETER_M, PERSON_DIAMETER_M,
                                                                             PERSON_HEIGHT_M))
        out.append(_t("vision_msgs/msg/Detection3D")(header=hdr, results=[hyp], bbox=box, id=str(p.id)))
    return _t("vision_msgs/msg/Detection3DArray")(header=hdr, detections=out)


@dataclass(frozen=True)
class Colour:
    r: float
    g: float
    b: float
    a: float = 1.0

    def msg(self) -> Any:
        return _t("std_msgs/msg/ColorRGBA")(r=self.r, g=self.g, b=self.b, a=self.a)


PERSON_COLOUR, ARROW_COLOUR, TEXT_COLOUR = Colour(0.3, 0.9, 0.3, 0.8), Colour(1.0, 0.85, 0.3), Colour(1.0, 1.0, 1.0)


def _marker(hdr: Any, ns: str, mid: int, kind: int, action: int, pose: Any, scale: Any, colour: Colour,
            text: str = "") -> Any:
    m = _t("visualization_msgs/msg/Marker")
    duration = _t("builtin_interfaces/msg/Duration")(sec=0, nanosec=MARKER_LIFETIME_NS)
    return m(header=hdr, ns=ns, id=mid, type=kind, action=action, pose=pose, scale=scale, color=colour.msg(),
             lifetime=duration, frame_locked=False, points=[], colors=[], texture_resource="",
             texture=_t("sensor_msgs/msg/CompressedImage")(header=hdr, format="", data=np.zeros(0, np.uint8)),
             uv_coordinates=[], text=text, mesh_resource="",
             mesh_file=_t("visualization_msgs/msg/MeshFile")(filename="", data=np.zeros(0, np.uint8)),
             mesh_use_embedded_materials=False)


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


def markers(people: People, stamp_ns: int, frame_id: str) -> Any:
    """For RViz and Foxglove: DELETEALL first, then a cylinder a person, an arrow along their
    velocity, and a text with id, distance, °C and speed."""
    m = _t("visualization_msgs/msg/Marker")
    hdr = header(stamp_ns, frame_id)
    zero = _vector(0, 0, 0)
    out = [_marker(hdr, "", 0, m.CUBE, m.DELETEALL, _pose(0, 0, 0), zero, TEXT_COLOUR)]
    for p in people.people:
        if p.position_m is None:
            continue
        x, y = _ground(p.position_m)
        out.append(_marker(hdr, "people", p.id, m.CYLINDER, m.ADD, _pose(x, y, PERSON_HEIGHT_M / 2),
                           _vector(PERSON_DIAMETER_M, PERSON_DIAMETER_M, PERSON_HEIGHT_M), PERSON_COLOUR))
        if p.velocity_mps is not None and p.speed_mps:
            yaw = math.atan2(p.velocity_mps[1], p.velocity_mps[0])
            out.append(_marker(hdr, "velocity", p.id, m.ARROW, m.ADD, _pose(x, y, 1.0, yaw),
                               _vector(max(p.speed_mps, 0.05), 0.06, 0.06), ARROW_COLOUR))
        out.append(_marker(hdr, "labels", p.id, m.TEXT_VIEW_FACING, m.ADD, _pose(x, y, PERSON_HEIGHT_M + 0.3),
                           _vector(0, 0, 0.25), TEXT_COLOUR, label(p)))
    return _t("visualization_msgs/msg/MarkerArray")(markers=out)


def cloud(points: np.ndarray, names: Sequence[str], stamp_ns: int, frame_id: str) -> Any:
    """A PointCloud2 of float32 columns (``points`` [N, len(names)]), unordered (height 1)."""
    pts = np.ascontiguousarray(points, dtype="<f4").reshape(-1, len(names))
    field = _t("sensor_msgs/msg/PointField")
    fields = [field(name=n, offset=4 * i, datatype=FLOAT32, count=1) for i, n in enumerate(names)]
    step = 4 * len(names)
    return _t("sensor_msgs/msg/PointCloud2")(
        header=header(stamp_ns, frame_id), height=1, width=pts.shape[0], fields=fields, is_bigendian=False,
        point_step=step, row_step=step * pts.shape[0], data=pts.view(np.uint8).reshape(-1),
        is_dense=bool(np.isfinite(pts).all()))


def obstacle_cloud(obstacles: Obstacles, stamp_ns: int, frame_id: str, per_circle: int = 16,
                   heights_m: Sequence[float] = (0.2, 1.0)) -> Any:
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


def radar_cloud(targets: RadarTargets, stamp_ns: int, base_frame: str, radar_frame: str) -> Any:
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
