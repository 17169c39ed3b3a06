"""``[fleet]``: the fleet's server (`fusewatch fleet`), which keeps every robot's people in one map.

It reads every robot's ``people``, ``obstacles`` (the map frame), ``pose`` and health, merges a
person seen by several robots into one fleet person, keeps the sightings in a database and
publishes under ``fusewatch/<name>/`` (README, "The fleet's view").
"""

from __future__ import annotations

from pydantic import Field, field_validator, model_validator

from schemas import FleetPeople, Health, Obstacles, People, RobotPose, ZoneEvent
from service import keys
from service.config.base import ConfigModel
from service.runtime.step import Input, Output, Ports

EVENTS = "events"  # where the fleet says who entered and left each zone
DEPTH = 8192  # messages of every robot wait in one ring: 50 robots' 30 Hz for several seconds

FLEET_NAME = "fleet"  # the key element the fleet publishes under: no robot may take it


class Zone(ConfigModel):
    """A polygon in the map frame (``[[fleet.zones]]``): people in it are counted, entering and
    leaving are events."""

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$")
    polygon: list[tuple[float, float]] = Field(min_length=3, description="[[x, y], ...] in metres, map frame")

    @model_validator(mode="after")
    def _simple(self) -> Zone:
        problem = polygon_problem(self.polygon)
        if problem:
            raise ValueError(f"zone {self.name!r}: {problem}")
        return self


def polygon_problem(points: list[tuple[float, float]]) -> str | None:
    """Why these points are not a simple polygon (a self-crossing one has no inside), or None."""
    try:
        from shapely import Polygon
        from shapely.validation import explain_validity
    except ImportError as exc:  # an extra: the robot's own service never needs it
        raise ValueError("zones need shapely: pip install 'fusewatch[fleet]'") from exc
    poly = Polygon(points)
    if poly.is_valid and poly.area > 0:
        return None
    return f"the polygon is not simple ({explain_validity(poly)})" if not poly.is_valid else "the polygon has no area"


class FleetSettings(ConfigModel):
    name: str = Field(FLEET_NAME, pattern=r"^[A-Za-z0-9_\-]+$", description="the key element it publishes under")
    robots: str = Field("*", description="key expression of the robots it follows (a name, or * for every robot)")
    database: str = Field("/var/lib/fusewatch/fleet.db",
                          description="an SQLite file (WAL; no setup), or postgresql://user@host/db")
    keep_days: float = Field(30.0, gt=0, description="sightings older than this are deleted")
    batch_s: float = Field(0.5, gt=0, le=10, description="sightings are written together this often")
    memory_rows: int = Field(200_000, ge=1000, description="sightings kept while the database cannot take them; "
                                                           "beyond this the oldest are dropped and counted")
    rate_hz: float = Field(10.0, gt=0, le=50, description="how often fusewatch/<name>/people is published")
    gate_m: float = Field(0.7, gt=0, le=5, description="two robots' people this near (and as fast) are one person")
    gate_mps: float = Field(1.0, gt=0, le=5, description="... whose velocities differ by at most this")
    merge_after_s: float = Field(0.3, ge=0, le=10, description="two fleet people within the gate this long are one")
    robot_rate_hz: float = Field(60.0, gt=0, le=1000, description="a robot's people or obstacles beyond this rate "
                                                                 "are shed (counted): one that floods costs the "
                                                                 "others nothing")
    stale_after_s: float = Field(1.0, gt=0, le=30, description="a robot's sighting older than this is no longer used")
    zones: list[Zone] = Field(default_factory=list)

    @field_validator("zones")
    @classmethod
    def _zone_names(cls, zones: list[Zone]) -> list[Zone]:
        names = [z.name for z in zones]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"zone names used twice: {', '.join(twice)}")
        return zones

    def ports(self) -> Ports:
        """What the fleet's server reads of every robot it follows, and what it publishes."""
        return Ports((Input(keys.OBSTACLES, (Obstacles,), depth=DEPTH, robots=self.robots),
                      Input(keys.PEOPLE, (People,), depth=DEPTH, robots=self.robots),
                      Input(keys.POSE, (RobotPose,), depth=DEPTH, optional=True, robots=self.robots),
                      Input(keys.health("*"), (Health,), depth=DEPTH, robots=self.robots)),
                     (Output(keys.PEOPLE, FleetPeople), Output(EVENTS, ZoneEvent)))
