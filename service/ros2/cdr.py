"""Little-endian CDR (XCDR1, what rmw_zenoh's payloads and rosbag2's MCAP hold) written straight
from fusewatch's messages for the topics sent at the camera's rate: Detection3DArray,
MarkerArray and PointCloud2. Building rosbags' message objects and serialising them took 0.085 ms
a people message of six and 0.28 ms its MarkerArray; these take 0.029 and 0.17 (measured beside
each other, docs/PERFORMANCE.md), and write the same bytes: a test holds them byte-equal to
rosbags' serialiser and decoder.

Rules relied on (OMG DDS-XTypes 1.3, 7.4.3.5, as ROS 2's Fast-CDR writes them): the 4-byte
encapsulation header 00 01 00 00, then each primitive aligned to its own size counted from the
end of that header; a string is a uint32 length counting its NUL, its bytes and the NUL; a
sequence is a uint32 count and its elements; a fixed array its elements alone."""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, no options


class Writer:
    """A CDR buffer; positions (for alignment) count from after the encapsulation header."""

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION)

    def align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += bytes(pad)

    def pack(self, fmt: str, size: int, *values: float | int | bool) -> None:
        """Values of one width (``size``, the alignment), packed by ``fmt`` (little-endian)."""
        self.align(size)
        self.buf += struct.pack(fmt, *values)

    def u32(self, v: int) -> None:
        self.pack("<I", 4, v)

    def string(self, s: str) -> None:
        raw = s.encode()
        self.u32(len(raw) + 1)
        self.buf += raw + b"\x00"

    def octets(self, data: bytes | memoryview) -> None:
        """A uint8[] (or any 1-byte sequence): count and bytes."""
        self.u32(len(data))
        self.buf += data

    def header(self, stamp_ns: int, frame_id: str) -> None:
        self.pack("<iI", 4, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)
        self.string(frame_id)

    def pose(self, x: float, y: float, z: float, q: Sequence[float]) -> None:
        """geometry_msgs/Pose: a Point and a Quaternion (x, y, z, w), seven float64."""
        self.pack("<7d", 8, x, y, z, *q)

    def bytes(self) -> bytes:
        return bytes(self.buf)


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


ZERO_COVARIANCE = bytes(36 * 8)


def detection3d_array(stamp_ns: int, frame_id: str, people: Sequence[tuple[str, float, tuple[float, float, float],
                                                                          tuple[float, float, float, float]]],
                      size: tuple[float, float, float]) -> bytes:
    """vision_msgs/Detection3DArray: one Detection3D a (id, score, centre, orientation), each with
    one "person" hypothesis at the box's pose (zero covariance) and a box of ``size``."""
    w = Writer()
    w.header(stamp_ns, frame_id)
    w.u32(len(people))
    for pid, score, (x, y, z), q in people:
        w.header(stamp_ns, frame_id)
        w.u32(1)  # results: one hypothesis
        w.string("person")
        w.pack("<d", 8, score)
        w.pose(x, y, z, q)
        w.buf += ZERO_COVARIANCE  # float64[36], 8-aligned after the pose
        w.pose(x, y, z, q)  # bbox.center
        w.pack("<3d", 8, *size)
        w.string(pid)
    return w.bytes()


class Marker:
    """One marker of a MarkerArray, as the fast writer takes it."""

    __slots__ = ("ns", "id", "kind", "action", "position", "orientation", "scale", "colour", "lifetime_ns", "text")

    def __init__(self, ns: str, mid: int, kind: int, action: int, position: tuple[float, float, float],
                 orientation: tuple[float, float, float, float], scale: tuple[float, float, float],
                 colour: tuple[float, float, float, float], lifetime_ns: int, text: str = "") -> None:
        self.ns, self.id, self.kind, self.action = ns, mid, kind, action
        self.position, self.orientation, self.scale = position, orientation, scale
        self.colour, self.lifetime_ns, self.text = colour, lifetime_ns, text


def marker_array(stamp_ns: int, frame_id: str, markers: Sequence[Marker]) -> bytes:
    """visualization_msgs/MarkerArray (Jazzy's Marker, with texture and mesh_file) of plain
    markers: no points, colours, texture or mesh."""
    w = Writer()
    w.u32(len(markers))
    for m in markers:
        w.header(stamp_ns, frame_id)
        w.string(m.ns)
        w.pack("<3i", 4, m.id, m.kind, m.action)
        w.pose(*m.position, m.orientation)
        w.pack("<3d", 8, *m.scale)
        w.pack("<4f", 4, *m.colour)
        w.pack("<iI", 4, 0, m.lifetime_ns)
        w.buf += b"\x00"  # frame_locked
        w.u32(0)  # points
        w.u32(0)  # colors
        w.string("")  # texture_resource
        w.header(stamp_ns, frame_id)  # texture: an empty CompressedImage
        w.string("")
        w.u32(0)
        w.u32(0)  # uv_coordinates
        w.string(m.text)
        w.string("")  # mesh_resource
        w.string("")  # mesh_file.filename
        w.u32(0)  # mesh_file.data
        w.buf += b"\x00"  # mesh_use_embedded_materials
    return w.bytes()


FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32


def point_cloud2(stamp_ns: int, frame_id: str, points: np.ndarray, names: Sequence[str]) -> bytes:
    """sensor_msgs/PointCloud2 of float32 columns (``points`` [N, len(names)]), unordered."""
    pts = np.ascontiguousarray(points, dtype="<f4").reshape(-1, len(names))
    w = Writer()
    w.header(stamp_ns, frame_id)
    step = 4 * len(names)
    w.pack("<II", 4, 1, pts.shape[0])  # height, width
    w.u32(len(names))
    for i, n in enumerate(names):
        w.string(n)
        w.pack("<I", 4, 4 * i)
        w.buf += bytes((FLOAT32,))
        w.pack("<I", 4, 1)
    w.buf += b"\x00"  # is_bigendian
    w.pack("<II", 4, step, step * pts.shape[0])
    w.octets(pts.tobytes())
    w.buf += b"\x01" if bool(np.isfinite(pts).all()) else b"\x00"
    return w.bytes()
