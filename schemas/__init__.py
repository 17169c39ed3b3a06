"""fusewatch messages: one pydantic model per message that crosses Zenoh.

Every message travels as a msgpack map ``{"schema": "People/1", "header": {...}, "body": {...}}``
(see :mod:`schemas.codec`); numpy arrays travel as ``{"dtype", "shape", "data"}`` maps.

    >>> from schemas import People, Header, encode, decode
    >>> payload = encode(People(people=[]), Header(robot="r1", source="detect"))
    >>> decode(payload, People).body
    People(people=[])
"""

from schemas.base import Header, Message, SchemaError
from schemas.codec import Envelope, decode, encode
from schemas.messages import (
    MESSAGES,
    Calibration,
    ConfigSnapshot,
    FleetHistory,
    FleetPeople,
    FleetPerson,
    FleetRecord,
    FleetRobot,
    FleetSighting,
    FusedFrame,
    Health,
    LaserScan,
    Obstacle,
    Obstacles,
    People,
    Person,
    RadarCube,
    RadarPoints,
    RadarTarget,
    RadarTargets,
    RangeDopplerMap,
    RGBDFrame,
    RobotPose,
    SimTruth,
    StageLatency,
    Terrain,
    ThermalFrame,
    ToFFrame,
    TruthPerson,
    ZoneEvent,
    ZoneMinute,
    ZoneMinutes,
    message_class,
)

__all__ = [
    "MESSAGES",
    "Calibration",
    "ConfigSnapshot",
    "Envelope",
    "FleetHistory",
    "FleetPeople",
    "FleetPerson",
    "FleetRecord",
    "FleetRobot",
    "FleetSighting",
    "FusedFrame",
    "Header",
    "Health",
    "LaserScan",
    "Message",
    "Obstacle",
    "Obstacles",
    "People",
    "Person",
    "RGBDFrame",
    "RobotPose",
    "RadarCube",
    "RadarPoints",
    "RadarTarget",
    "RadarTargets",
    "RangeDopplerMap",
    "SchemaError",
    "SimTruth",
    "StageLatency",
    "Terrain",
    "ThermalFrame",
    "ToFFrame",
    "TruthPerson",
    "ZoneEvent",
    "ZoneMinute",
    "ZoneMinutes",
    "decode",
    "encode",
    "message_class",
]
