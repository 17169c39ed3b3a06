"""ROS 2 messages -> fusewatch messages (plain functions on rosbags' decoded messages).

Each raises ValueError on a message fusewatch cannot take (an encoding it does not know, sizes
that disagree), which the runner counts and drops."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from schemas import LaserScan, RadarPoints
from schemas.messages import Intrinsics

KELVIN = 273.15
CENTIKELVIN = 0.01  # °C = counts * 0.01 - 273.15: a 32FC1 °C image carried as counts (as a radiometric Lepton's)


def laser(msg: Any) -> LaserScan:
    ranges = np.asarray(msg.ranges, np.float32).copy()
    ranges[(ranges < msg.range_min) | (ranges > msg.range_max)] = np.nan  # REP 117: out of range is no return
    if msg.angle_increment <= 0:
        raise ValueError(f"angle_increment {msg.angle_increment} is not positive")
    return LaserScan(angle_min_rad=float(msg.angle_min), angle_increment_rad=float(msg.angle_increment),
                     range_min_m=float(msg.range_min), range_max_m=float(msg.range_max), ranges_m=ranges)


CHANNELS = {"bgr8": 3, "rgb8": 3, "mono8": 1, "bgra8": 4, "rgba8": 4, "16UC1": 1, "mono16": 1, "32FC1": 1}
DTYPES = {"16UC1": "u2", "mono16": "u2", "32FC1": "f4"}


def pixels(msg: Any) -> np.ndarray:
    """A sensor_msgs/Image's pixels as [H, W] or [H, W, C], rows unpadded."""
    enc = msg.encoding
    if enc not in CHANNELS:
        raise ValueError(f"image encoding {enc!r} is not one of {', '.join(CHANNELS)}")
    dtype = np.dtype(DTYPES.get(enc, "u1")).newbyteorder(">" if msg.is_bigendian else "<")
    c, h, w = CHANNELS[enc], int(msg.height), int(msg.width)
    row = w * c * dtype.itemsize
    data = np.asarray(msg.data, np.uint8)
    if msg.step < row or data.size < msg.step * h:
        raise ValueError(f"{enc} image {w}x{h}: {data.size} bytes, step {msg.step}, needs {row} a row")
    rows = data[: msg.step * h].reshape(h, msg.step)[:, :row]
    out = np.ascontiguousarray(rows).view(dtype).reshape((h, w, c) if c > 1 else (h, w))
    return out.astype(dtype.newbyteorder("="), copy=False)


def bgr(msg: Any) -> np.ndarray:
    """A colour Image (or CompressedImage) as BGR8."""
    if hasattr(msg, "format"):
        img = cv2.imdecode(np.asarray(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"compressed image ({msg.format}) does not decode")
        return np.asarray(img)
    px = pixels(msg)
    if msg.encoding == "bgr8":
        return px
    convert = {"rgb8": cv2.COLOR_RGB2BGR, "mono8": cv2.COLOR_GRAY2BGR, "bgra8": cv2.COLOR_BGRA2BGR,
               "rgba8": cv2.COLOR_RGBA2BGR}.get(msg.encoding)
    if convert is None:
        raise ValueError(f"a colour image cannot be {msg.encoding}")
    return np.asarray(cv2.cvtColor(px, convert))


def depth_mm(msg: Any) -> np.ndarray:
    """An aligned depth Image as uint16 mm (0 = no reading): 16UC1 is mm already, 32FC1 is metres."""
    px = pixels(msg)
    if msg.encoding in ("16UC1", "mono16"):
        return px.astype(np.uint16, copy=False)
    if msg.encoding == "32FC1":
        mm = np.nan_to_num(px * 1000.0, nan=0.0, posinf=0.0, neginf=0.0)
        return np.clip(np.rint(mm), 0, 65535).astype(np.uint16)
    raise ValueError(f"a depth image must be 16UC1 (mm) or 32FC1 (m), not {msg.encoding}")


def thermal_counts(msg: Any, celsius_per_count: float, celsius_offset: float) -> tuple[np.ndarray, float, float]:
    """A thermal Image as (counts, °C per count, °C offset): 16UC1 with the configured radiometric
    model, 32FC1 °C as centikelvin counts."""
    px = pixels(msg)
    if msg.encoding in ("16UC1", "mono16"):
        return px.astype(np.uint16, copy=False), celsius_per_count, celsius_offset
    if msg.encoding == "32FC1":
        ck = np.clip(np.rint((np.nan_to_num(px, nan=-KELVIN) + KELVIN) / CENTIKELVIN), 0, 65535)
        return ck.astype(np.uint16), CENTIKELVIN, -KELVIN
    raise ValueError(f"a thermal image must be 16UC1 (counts) or 32FC1 (°C), not {msg.encoding}")


def intrinsics(info: Any) -> Intrinsics:
    k = np.asarray(info.k, float)
    if k[0] <= 0 or k[4] <= 0:
        raise ValueError(f"camera_info has no focal length (k = {k.tolist()})")
    return Intrinsics(fx=float(k[0]), fy=float(k[4]), cx=float(k[2]), cy=float(k[5]))


def radar_points(msg: Any) -> RadarPoints:
    """A PointCloud2 with float32 x, y, z and optionally velocity and snr (radar frame)."""
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in ("x", "y", "z") if n not in fields]
    if missing:
        raise ValueError(f"point cloud has no {', '.join(missing)} field")
    n = int(msg.width) * int(msg.height)
    data = np.asarray(msg.data, np.uint8)
    if data.size < n * msg.point_step:
        raise ValueError(f"point cloud of {n} points needs {n * msg.point_step} bytes, has {data.size}")
    rows = data[: n * msg.point_step].reshape(n, msg.point_step)

    def column(name: str) -> np.ndarray:
        f = fields.get(name)
        if f is None:
            return np.zeros(n, np.float32)
        if f.datatype != 7:
            raise ValueError(f"point field {name} is not FLOAT32 (datatype {f.datatype})")
        return np.ascontiguousarray(rows[:, f.offset:f.offset + 4]).view("<f4").reshape(n).astype(np.float32)

    xyz = np.stack([column("x"), column("y"), column("z")], axis=1)
    return RadarPoints(xyz_m=xyz, radial_velocity_mps=column("velocity"), snr_db=column("snr"))
