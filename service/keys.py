"""The Zenoh key table (docs/WIRE.md), in one place. Every key lives under ``fusewatch/<robot>/``."""

from __future__ import annotations

ROOT = "fusewatch"


def key(robot: str, suffix: str) -> str:
    return f"{ROOT}/{robot}/{suffix}"


def raw(sensor_class: str, sensor_id: str) -> str:
    return f"raw/{sensor_class}/{sensor_id}"


def fused(sensor_id: str) -> str:
    return f"fused/{sensor_id}"


RADAR_TARGETS = "radar/targets"
RADAR_RDMAP = "radar/range_doppler"
PEOPLE = "people"
OBSTACLES = "obstacles"
POSE = "pose"  # the robot's pose in the map, when something localises it (the ROS 2 process)
TERRAIN = "terrain"
SIM_TRUTH = "sim/truth"
Q_PEOPLE = "q/people"
Q_PEOPLE_HISTORY = "q/people/history"
Q_HEALTH = "q/health"
Q_CALIBRATION = "q/calibration"
Q_CONFIG = "q/config"


def health(process: str) -> str:
    return f"health/{process}"


def alive(process: str) -> str:
    """Each process's liveliness token: it vanishes when the process (or its link) does."""
    return f"alive/{process}"


def robot_of(full_key: str) -> str:
    """``fusewatch/robot1/people`` -> ``robot1``."""
    parts = str(full_key).split("/")
    return parts[1] if len(parts) > 1 and parts[0] == ROOT else ""
