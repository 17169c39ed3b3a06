"""The ROS 2 message types fusewatch speaks, from rosbags' Jazzy type store (whose Kilted and
Lyrical stores give the same hashes), with vision_msgs (not built in) registered from its 4.1.1
message definitions. CDR in and out, and each type's RIHS01 hash, come from here."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

# vision_msgs 4.1.1 (ros-perception/vision_msgs, msg/*.msg), comments left out: the hash is of
# the fields alone, and Detection3DArray's must be RIHS01_793f5eab... (docs/ROS2.md)
VISION_MSGS = {
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose":
        "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n",
    "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size\n",
    "vision_msgs/msg/Detection3D":
        "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\nvision_msgs/BoundingBox3D bbox\n"
        "string id\n",
    "vision_msgs/msg/Detection3DArray": "std_msgs/Header header\nvision_msgs/Detection3D[] detections\n",
}

DETECTIONS = "vision_msgs/msg/Detection3DArray"
MARKERS = "visualization_msgs/msg/MarkerArray"
POINTS = "sensor_msgs/msg/PointCloud2"
SCAN = "sensor_msgs/msg/LaserScan"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF = "tf2_msgs/msg/TFMessage"
POSE = "geometry_msgs/msg/PoseWithCovarianceStamped"


@lru_cache(maxsize=1)
def store() -> Typestore:
    ts = get_typestore(Stores.ROS2_JAZZY)
    found: dict[str, Any] = {}
    for name, text in VISION_MSGS.items():
        found.update(get_types_from_msg(text, name))
    ts.register(found)
    return ts


def type_hash(msgtype: str) -> str:
    return str(store().hash_rihs01(msgtype))


def types(msgtype: str) -> Any:
    """The module-like namespace of message classes (``types(DETECTIONS).Header`` etc. come from store().types)."""
    return store().types[msgtype]


def cdr(msg: Any, msgtype: str) -> bytes:
    """A message as rmw_zenoh's payload: little-endian CDR with its 4-byte encapsulation header."""
    return bytes(store().serialize_cdr(msg, msgtype))


def from_cdr(payload: bytes, msgtype: str) -> Any:
    """A payload decoded (ValueError and friends when it is not that type's CDR)."""
    return store().deserialize_cdr(payload, msgtype)


def definition(msgtype: str) -> str:
    """The type's ros2msg definition with its dependencies (what a rosbag2 MCAP schema holds)."""
    text, _digest = store().generate_msgdef(msgtype, ros_version=2)
    return str(text)
