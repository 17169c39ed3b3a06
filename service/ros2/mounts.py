"""Each sensor's mount from the configuration as a ROS frame under the base frame (/tf_static).

The RGB-D camera's frame is its optical frame (x right, y down, z forward: what its images are
in); the radar's is its own (x right, y forward, z up, TI's convention, what its targets' xyz are
in); the laser's is REP 103's (x forward, angles counter-clockwise). The thermal camera is
registered onto the RGB-D camera, so its images are given in the camera's frame."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from service.config import FusewatchConfig
from service.config.workers import LevelMount
from service.detect.measurement.camera import CameraPose
from service.ros2.to_ros import Mount

RADAR_TO_LEVEL = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # radar x right, y forward


def _mount(frame: str, rotation: np.ndarray, origin: np.ndarray) -> Mount:
    x, y, z, w = (float(v) for v in Rotation.from_matrix(rotation).as_quat())
    return Mount(frame, (float(origin[0]), float(origin[1]), float(origin[2])), (x, y, z, w))


def _level(mount: LevelMount) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(mount.yaw_rad), np.sin(mount.yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([mount.x_m, mount.y_m, mount.z_m])


def sensor_mounts(cfg: FusewatchConfig) -> list[Mount]:
    """The mounts the configuration knows: the camera the detector reads, the radar the radar
    worker reads, the laser the detector reads."""
    w = cfg.workers
    out: list[Mount] = []
    camera = cfg.sensor(w.detect.frames_of(cfg))
    if w.detect.enabled and camera is not None:
        pose = CameraPose.of(w.detect.camera)
        out.append(_mount(camera.name, pose.rotation(), pose.origin))
    if w.radar.enabled and cfg.sensor(w.radar.radar) is not None:
        yaw, origin = _level(w.radar.mount)
        out.append(_mount(w.radar.radar, yaw @ RADAR_TO_LEVEL, origin))
    if w.detect.enabled and w.detect.laser and cfg.sensor(w.detect.laser) is not None:
        yaw, origin = _level(w.detect.laser_mount)
        out.append(_mount(w.detect.laser, yaw, origin))
    return out
