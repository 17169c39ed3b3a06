"""The robot's pose in the map from ROS 2: a PoseWithCovarianceStamped (AMCL's /amcl_pose), or
the chain of transforms on /tf from the map frame down to the base frame (map -> odom ->
base_link), on the ground plane (x, y, yaw)."""

from __future__ import annotations

import math
from typing import Any

from schemas import RobotPose

Planar = tuple[float, float, float]  # x, y, yaw of a child frame in its parent


def yaw_of(q: Any) -> float:
    """The rotation about z of a quaternion (x, y, z, w)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def from_pose(msg: Any, frame: str) -> RobotPose:
    p = msg.pose.pose
    return RobotPose(frame=frame, x_m=float(p.position.x), y_m=float(p.position.y), yaw_rad=yaw_of(p.orientation))


def compose(a: Planar, b: Planar) -> Planar:
    """b (given in a's frame) in a's parent."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]


class TfTree:
    """The newest transform to each child frame, and the pose of one frame in an ancestor."""

    def __init__(self) -> None:
        self.parent: dict[str, tuple[str, Planar]] = {}

    def take(self, msg: Any) -> None:
        for t in msg.transforms:
            tr = t.transform
            self.parent[str(t.child_frame_id).lstrip("/")] = (
                str(t.header.frame_id).lstrip("/"), (float(tr.translation.x), float(tr.translation.y), yaw_of(tr.rotation)))

    def lookup(self, ancestor: str, frame: str) -> Planar | None:
        """FRAME's pose in ANCESTOR, when the chain between them is known."""
        pose: Planar = (0.0, 0.0, 0.0)
        seen = {frame}
        while frame != ancestor:
            step = self.parent.get(frame)
            if step is None or step[0] in seen:
                return None
            frame, up = step[0], step[1]
            seen.add(frame)
            pose = compose(up, pose)
        return pose
