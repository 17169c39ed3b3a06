"""The RGB-D camera's pose on the robot: optical frame <-> base frame."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from service.config.workers import CameraMount, LevelMount


@dataclass(frozen=True)
class CameraPose:
    """Camera at (x_m, y_m, height_m) in the base frame, pitched down by pitch_rad, yawed by yaw_rad."""

    x_m: float = 0.0
    y_m: float = 0.0
    height_m: float = 1.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0

    @classmethod
    def of(cls, mount: CameraMount | LevelMount) -> CameraPose:
        """The pose of a configured mount: a camera's, or a level sensor's (its z is its height)."""
        if isinstance(mount, LevelMount):
            return cls(x_m=mount.x_m, y_m=mount.y_m, height_m=mount.z_m, yaw_rad=mount.yaw_rad)
        return cls(**mount.model_dump())

    def rotation(self) -> np.ndarray:
        """R such that base = R @ optical + t (built once: the pose does not change)."""
        return self._rotation

    @cached_property
    def _rotation(self) -> np.ndarray:
        # optical (x right, y down, z fwd) -> level camera frame in base axes (x fwd, y left, z up)
        o2b = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        pitch = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])  # positive pitch looks down
        cy, sy = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        yaw = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        result: np.ndarray = yaw @ pitch @ o2b
        return result

    @cached_property
    def _origin(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.height_m])

    @property
    def origin(self) -> np.ndarray:
        """t such that base = R @ optical + t: the camera's position on the robot."""
        return self._origin

    def rotation_level(self) -> np.ndarray:
        """The axes of a level sensor (x forward, y left, z up) at this yaw, in base axes."""
        cy, sy = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])

    def to_base(self, p_opt: np.ndarray) -> np.ndarray:
        result: np.ndarray = np.asarray(p_opt, float) @ self._rotation.T + self._origin
        return result

    def height_slope(self, rows: np.ndarray) -> np.ndarray:
        """Per image row (y/z in the optical frame): base height = h - depth * slope."""
        return np.float32(math.sin(self.pitch_rad)) + np.float32(math.cos(self.pitch_rad)) * rows

    def to_optical(self, p_base: np.ndarray) -> np.ndarray:
        result: np.ndarray = (np.asarray(p_base, float) - self._origin) @ self._rotation
        return result
